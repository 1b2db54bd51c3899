"""``eval/core/results``: method names parse and print back, and results.json round-trips through ``E1Results``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.core.e1 import run_e1
from prismatic_cab.eval.core.results import CONSTANT_CONTROL, E1Results, MethodId, is_control
from prismatic_cab.eval.core.scores_io import ScoreRecord


@pytest.mark.parametrize("name, want", [
    ("cab/full", MethodId("cab", "full")),
    ("cab_tiny/after", MethodId("cab_tiny", "after")),
    ("runs/x/before", MethodId("runs/x", "before")),
    ("binary", MethodId("binary")),
    ("runs/x/hazard", MethodId("runs/x/hazard")),        # a baseline's score name is no readout
    ("cab/full/shuffled", MethodId("cab/full/shuffled")),
    ("my-detector/v2", MethodId("my-detector/v2")),
    (CONSTANT_CONTROL, MethodId("control", "constant")),
])
def test_method_names_parse_and_print_back(name, want):
    assert MethodId.parse(name) == want and str(want) == name


@pytest.mark.parametrize("bad, expect", [
    ("", "non-empty string"), (None, "non-empty string"), ("/full", "no name before it"),
])
def test_method_name_errors_name_the_name(bad, expect):
    with pytest.raises(ValueError, match=expect):
        MethodId.parse(bad, "scores.jsonl:3")


def test_method_id_fields_are_checked_and_controls_are_named():
    with pytest.raises(ValueError, match="readout"):
        MethodId("cab", "sideways")
    with pytest.raises(ValueError, match="name"):
        MethodId("", "full")
    assert MethodId("cab", "full").shuffled() == "cab/full/shuffled"
    assert is_control("cab/full/shuffled") and is_control(CONSTANT_CONTROL) and not is_control("cab/full")


def bank(split: str, seed: int) -> list[ScoreRecord]:
    rng = np.random.default_rng(seed)
    out = []
    for task in ("craft:stick", "mine:oak_log"):
        for i in range(6):
            t_star = int(rng.integers(10, 40)) if i % 3 else None
            base = rng.random(60) * 0.2
            good = base.copy()
            if t_star is not None:
                good[t_star - 1:t_star + 2] = 3.0
            ep = f"{split}-{task}-{i}"
            out += [ScoreRecord("cab/full", ep, task, t_star, good), ScoreRecord("binary", ep, task, t_star, base)]
    return out


def test_results_round_trip_keeps_every_key_and_its_order(tmp_path):
    res = run_e1(bank("dev", 0), bank("test", 1), tmp_path, bootstrap=20)
    typed = E1Results.from_json(res, "results")
    assert json.dumps(typed.to_json()) == json.dumps(res)   # same keys, same order, same values
    assert list(res) == ["delta", "n_bootstrap", "seed", "n_episodes", "n_events", "always_fire_f1", "calibrated_by",
                         "groups", "reference", "calibration_file", "methods", "paired"]   # the layout, pinned
    assert list(res["methods"]["binary"]) == ["calibration", "dev", "test", "ci"]
    assert list(res["methods"]["binary"]["test"]) == ["tp", "fn", "fp", "tn", "precision", "recall", "f1",
                                                      "false_completion", "group_f1", "r_worst", "oneshot",
                                                      "step_auroc", "step_ap", "step_base_rate"]
    saved = json.loads((tmp_path / "results.json").read_text())
    assert E1Results.load(tmp_path / "results.json").to_json() == saved
    row = typed.row(MethodId("cab", "full"))
    assert row.test.f1 == res["methods"]["cab/full"]["test"]["f1"] and row.calibration.L >= 1
    assert typed.paired_of("binary") is typed.paired["cab/full - binary"]
    with pytest.raises(KeyError, match=r"no row for method 'hazard' \(rows: \['binary', 'cab/full'\]\)"):
        typed.row("hazard")


@pytest.mark.parametrize("path, expect", [
    (("methods", "cab/full", "test", "f1"), r"methods\.cab/full\.test: missing field 'f1'"),
    (("methods", "cab/full", "test", "oneshot", "premature"), r"test\.oneshot: missing field 'premature'"),
    (("methods", "binary", "calibration", "theta"), r"methods\.binary\.calibration: .*'theta'"),
    (("paired",), "missing field 'paired'"),
])
def test_a_missing_field_is_named(tmp_path, path, expect):
    run_e1(bank("dev", 0), bank("test", 1), tmp_path, bootstrap=10)
    data = json.loads((tmp_path / "results.json").read_text())
    node = data
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    (tmp_path / "results.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=expect):
        E1Results.load(tmp_path / "results.json")


def test_a_method_id_has_one_form_per_name():
    assert MethodId("control/constant") == MethodId("control", "constant") == MethodId.parse("control/constant")
    assert MethodId("cab/full", "before") == MethodId.parse("cab/full/before")
