"""``study/levers``: the lever ledger under the report's targets -- each missed target with the levers filed under it,
a ledger line that names a target the report lacks or misses a number refused with its file and line, and the
repository's own ledger valid against the targets a full study reports."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from prismatic_cab.study.levers import LedgerError, levers_section, load_levers
from prismatic_cab.study.targets import Target

LEDGER = Path(__file__).resolve().parents[1] / "docs" / "results" / "testbed_levers.jsonl"


def target(key, met, what=None):
    return Target(key, what or key, ">= 85.0", 0.571, [0.42, 0.70], met, False if met is False else True)


def line(**change):
    d = {"target": "cab/full E1 F1", "lever": "scheduled sampling 0.5",
         "change": "--model.completion.scheduled_sampling 0.5",
         "measured_row": "cab/full deployed", "setting": "study banks, test 48 episodes", "before": 57.1, "after": 78.9,
         "difference": {"value": 21.7, "ci": [7.6, 36.8], "paired": True}, "adopted": True, "date": "2026-12-24",
         "source": "docs/results/testbed_sweep.md"}
    return {**d, **change}


def write(path, *lines):
    path.write_text("\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines) + "\n")
    return path


KEYS = {"cab/full E1 F1", "cab/full step AUROC", "cab Single-SR", "binary Single-SR"}


def test_each_missed_target_lists_its_levers_in_date_order_and_a_target_without_one_says_so(tmp_path):
    ledger = write(tmp_path / "l.jsonl",
                   line(lever="aa later", date="2026-12-24"), "",
                   line(lever="zz earlier", date="2026-12-18", difference=None, adopted=False),
                   line(target="cab/full step AUROC", lever="pair", before=0.766, after=0.793, difference=None),
                   line(target="binary Single-SR", lever="met anyway"))
    levers = load_levers(ledger, KEYS)
    rows = [(target("cab/full E1 F1", False), True), (target("cab/full step AUROC", False), False),
            (target("cab Single-SR", False, "cab Single-SR (96 episodes)"), True),
            (target("binary Single-SR", True), True)]
    text = "\n".join(levers_section(levers, rows, "l.jsonl"))
    f1 = text.index("**cab/full E1 F1**")
    assert f1 < text.index("| zz earlier |") < text.index("| aa later |") < text.index("**cab/full step AUROC**")
    assert "| 57.1 | 78.9 | +21.7 [+7.6, +36.8] | yes | 2026-12-24 | S1 |" in text   # percent targets: 1 decimal
    assert "S1: docs/results/testbed_sweep.md." in text and "2 lever(s), 2 moved it toward the goal" in text
    assert "| zz earlier | `--model.completion.scheduled_sampling 0.5` |" in text
    assert "| n/a | no | 2026-12-18 |" in text
    assert "| 0.766 | 0.793 | n/a |" in text   # AUROC: a fraction, 3 decimals
    fc = target("cab/full False Completion", False)
    fc = Target(fc.key, fc.what, "<= 20.0", 0.53, None, False, False)
    lower = load_levers(write(tmp_path / "fc.jsonl", line(target=fc.key, before=52.9, after=70.6, difference=None),
                              line(target=fc.key, before=85.7, after=47.1, difference=None),
                              line(target=fc.key, before=60.0, after=40.0, difference=None)), {fc.key})
    assert "3 lever(s), 2 moved it toward the goal" in "\n".join(levers_section(lower, [(fc, True)], "fc"))
    share = Target("test bank episodes with an event", "share", "40.0-60.0", 0.646, None, False, False, (0.4, 0.6))
    nearer = load_levers(write(tmp_path / "share.jsonl",   # toward the band's middle (50), from either side
                               line(target=share.key, before=64.6, after=55.0, difference=None),
                               line(target=share.key, before=30.0, after=45.0, difference=None),
                               line(target=share.key, before=52.0, after=60.0, difference=None),
                               line(target=share.key, before=64.6, after=70.0, difference=None)), {share.key})
    assert "4 lever(s), 2 moved it toward the goal" in "\n".join(levers_section(nearer, [(share, True)], "s"))
    assert "**cab Single-SR (96 episodes)** (goal >= 85.0): no lever measured against it." in text
    assert "met anyway" not in text and "targets this study meets (not shown): binary Single-SR." in text
    assert "No lever ledger" in "\n".join(levers_section(None, rows, ""))


@pytest.mark.parametrize("bad, says", [
    (line(target="cab/full F1"), "field 'target': 'cab/full F1' is not a target of this report"),
    ({k: v for k, v in line().items() if k != "source"}, "missing field 'source'"),
    (line(notes="x"), "unknown field 'notes'"),
    (line(before=float("nan")), "field 'before': expected a finite number"),
    (line(adopted="yes"), "field 'adopted': expected true or false"),
    (line(setting=" "), "field 'setting': expected a non-empty string"),
    (line(difference={"value": 40.0, "ci": [7.6, 36.8], "paired": True}), "a finite value inside its ci"),
    (line(difference={"value": 21.7, "ci": [7.6, 36.8]}), "field 'difference': expected null or an object"),
    ("{not json", "not JSON"),
    (line(after=75.0), "field 'difference': 21.7 is not after - before (75.0 - 57.1)"),
    (line(target="cab/full step AUROC", before=0.676, after=71.8, difference=None), "an AUROC is a fraction"),
])
def test_a_bad_ledger_line_is_refused_naming_its_file_line_and_field(tmp_path, bad, says):
    ledger = write(tmp_path / "l.jsonl", line(), bad)
    with pytest.raises(LedgerError, match="l.jsonl:2: ") as err:
        load_levers(ledger, KEYS)
    assert says in str(err.value)


def test_an_unknown_target_passes_the_start_check_and_stops_the_report(tmp_path):
    ledger = write(tmp_path / "l.jsonl", line(target="not yet known"))
    assert load_levers(ledger, None)[0].target == "not yet known"   # the study's start cannot know the keys yet
    with pytest.raises(LedgerError, match="is not a target of this report"):
        load_levers(ledger, KEYS)
    with pytest.raises(LedgerError, match="holds no lever"):
        load_levers(write(tmp_path / "empty.jsonl", ""), KEYS)
    with pytest.raises(LedgerError, match="does not exist"):
        load_levers(tmp_path / "missing.jsonl", KEYS)


def test_the_repository_ledger_is_valid_against_a_full_reports_targets():
    methods = ("binary", "hazard", "progress", "signed_distance", "cab_when/full", "cab/full")
    keys = {"test bank episodes with an event",
            "cab/full step AUROC", "cab/full E1 F1", "cab/full False Completion", "cab/full one-shot F1",
            *(f"{m} F1 minus constant" for m in methods),
            *(f"{m.split('/')[0]} Single-SR" for m in methods), *(f"{m} Composite-SR, CD" for m in ("cab_when", "cab"))}
    levers = load_levers(LEDGER, keys)
    assert len(levers) >= 10 and {lv.target for lv in levers} >= {"cab/full E1 F1", "cab/full step AUROC"}
