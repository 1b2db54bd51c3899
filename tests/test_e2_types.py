"""``closed_loop/e2_types``: episode keys parse and print back; E2 entries and records round-trip or name the field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.closed_loop.e2_metrics import summarize_e2
from prismatic_cab.eval.closed_loop.e2_types import E2Results, EpisodeKey, record_from_json, record_to_json


def test_episode_keys_print_and_parse_back():
    key = EpisodeKey("cab", "cd", ("mine:oak_log", "craft:crafting_table"), 7)
    assert str(key) == "cab|cd|mine:oak_log+craft:crafting_table|0007"
    assert EpisodeKey.parse(str(key)) == key
    assert EpisodeKey.parse("cab|fs|mine:stone|0123").index == 123
    assert key.video_name() == "cab_cd_mine-oak_log+craft-crafting_table_0007"


@pytest.mark.parametrize("bad", ["cab|cd|mine:stone", "cab|cd|mine:stone|x1", "cab||mine:stone|0001",
                                 "a|b|c|0001|extra", 7])
def test_a_bad_episode_key_is_refused_naming_where(bad):
    with pytest.raises(ValueError, match=r"episodes\.jsonl:4: .* is not an E2 episode key"):
        EpisodeKey.parse(bad, "episodes.jsonl:4")


def entries():
    rng = np.random.default_rng(0)
    eps = []
    for sw in ("fs", "cd"):
        for i in range(6):
            first = 20 if rng.random() < 0.7 else None
            eps.append({"export": "cab", "switching": sw, "tasks": ["mine:stone", "craft:furnace"], "seed": i,
                        "first_success": [first, None], "switch_step": 25, "success": False, "t_star": first})
    return summarize_e2(eps, 20, how={"cab": True})["entries"]


def test_e2_results_round_trip_keeps_every_key_and_its_order(tmp_path):
    data = {"entries": entries()}
    typed = E2Results.from_json(data, "results.json")
    assert json.dumps(typed.to_json()) == json.dumps(data)
    cd = typed.entry("cab", "cd")
    assert cd.cell("overrun") == (data["entries"][1]["overrun"], data["entries"][1]["ci"]["overrun"])
    assert typed.entry("cab", "off") is None
    with pytest.raises(KeyError, match="no metric 'f1'"):
        cd.cell("f1")
    (tmp_path / "results.json").write_text(json.dumps(data, indent=2, sort_keys=True))
    assert E2Results.load(tmp_path / "results.json").to_json() == data


def test_a_missing_e2_field_is_named():
    data = {"entries": entries()}
    del data["entries"][1]["n_timed"]
    with pytest.raises(ValueError, match=r"results\.json: entries\[1\]: missing field 'n_timed'"):
        E2Results.from_json(data, "results.json")
    with pytest.raises(ValueError, match="missing field 'entries'"):
        E2Results.from_json({}, "results.json")


def test_records_are_checked_on_read_and_written_one_per_line():
    with pytest.raises(ValueError, match=r"episodes\.jsonl:2: not an E2 record \(no 'settings' field"):
        record_from_json({"key": "a|fs|mine:stone|0000", "export": "a", "switching": "fs", "tasks": ["mine:stone"],
                          "seed": 0, "first_success": [None]}, "episodes.jsonl:2")
    record = {"key": "a|fs|mine:stone|0000", "export": "a", "settings": {}}
    assert record_to_json(record) == json.dumps(record) + "\n"
