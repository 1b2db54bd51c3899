"""``study/report``: the verdict rule, the claims and control verdicts read through the typed results (no study run)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.closed_loop.e2_types import E2Entry, E2Results
from prismatic_cab.eval.core.e1 import run_e1
from prismatic_cab.eval.core.metrics import E2_METRICS
from prismatic_cab.eval.core.results import E1Results, MethodId
from prismatic_cab.eval.core.scores_io import ScoreRecord
from prismatic_cab.study.report import (
    FAILS,
    HOLDS,
    OPEN,
    action_decoding,
    better,
    learned,
    method_key,
    scripted_overrun,
    wall_clock,
)
from prismatic_cab.study.runner import StageRecord


def test_verdict_rule():
    assert better((0.2, [0.1, 0.3]), (0.6, [0.5, 0.7]), lower_is_better=True) == HOLDS
    assert better((0.6, [0.5, 0.7]), (0.2, [0.1, 0.3]), lower_is_better=True) == FAILS
    assert better((0.4, [0.2, 0.6]), (0.5, [0.3, 0.7]), lower_is_better=False) == OPEN
    assert better((None, [None, None]), (0.5, [0.3, 0.7]), lower_is_better=False) == OPEN


def entry(switching, overrun, premature, composite):
    rates = {m: None for m in E2_METRICS} | {"overrun": overrun, "premature": premature, "composite_sr": composite}
    return E2Entry("cab", switching, True, rates, 4, 0, 4, 4, 4, {m: [v, v] for m, v in rates.items()})


def test_scripted_claim_c_shows_premature_and_composite_sr_beside_overrun():
    rows = scripted_overrun(E2Results([entry("fs", 1.0, 0.0, 1.0), entry("cd", 0.0, 0.75, 0.0)]))
    row = rows["cab"]
    assert row["verdict"] == HOLDS and row["cd"] == (0.0, [0.0, 0.0]) and row["fs"] == (1.0, [1.0, 1.0])
    assert row["cd_premature"] == (0.75, [0.75, 0.75])   # the Overrun cut came from switching too early ...
    assert (row["cd_composite_sr"][0], row["fs_composite_sr"][0]) == (0.0, 1.0)   # ... and cost every composite


def stage(started, finished):
    return StageRecord("s", [], started, finished, 1.0, {})


def test_wall_clock_spans_first_start_to_last_finish():
    stages = {"a": stage("2026-12-14T02:00:00Z", "2026-12-14T02:30:00Z"),
              "b": stage("2026-12-14T02:10:00Z", "2026-12-14T03:15:30Z"),
              "c": stage("2026-12-14T02:20:00Z", "2026-12-14T02:40:00Z")}
    assert wall_clock(stages).startswith("75.5 min ")   # overlapping stages: not the sum of their seconds
    stages["c"] = stage(None, "2026-12-14T02:40:00Z")
    assert wall_clock(stages).startswith("not known") and "for c" in wall_clock(stages)


def controls_results(tmp_path) -> E1Results:
    """E1 of a detector that fires at t*, one that is as flat as the constant control, their shuffled scores and
    the constant control, on one small bank."""
    rng = np.random.default_rng(0)
    recs = {"dev": [], "test": []}
    for split in recs:
        for i in range(16):
            task = ("craft:stick", "mine:oak_log")[i % 2]
            t_star = int(rng.integers(10, 40)) if i % 4 else None
            good = rng.random(60) * 0.1
            if t_star is not None:
                good[t_star - 1:t_star + 2] = 3.0
            recs[split].append((f"{split}{i}", task, t_star, good))
    by_split = {}
    for split, eps in recs.items():
        shuffled = [eps[(i + 5) % len(eps)][3] for i in range(len(eps))]
        by_split[split] = [ScoreRecord("cab/full", e, t, s, g) for e, t, s, g in eps] + \
            [ScoreRecord("cab/full/shuffled", e, t, s, sh) for (e, t, s, _), sh in zip(eps, shuffled)] + \
            [ScoreRecord("control/constant", e, t, s, np.ones(60)) for e, t, s, _ in eps] + \
            [ScoreRecord(m, e, t, s, np.ones(60)) for m in ("flat/full", "flat/full/shuffled") for e, t, s, _ in eps]
    return E1Results.from_json(run_e1(by_split["dev"], by_split["test"], tmp_path, bootstrap=200), "results")


def test_a_method_is_learned_only_above_both_controls(tmp_path):
    rows = learned(controls_results(tmp_path))
    assert list(rows) == ["cab/full", "flat/full"] and rows["cab/full"]["status"] == "learned"
    assert rows["flat/full"]["status"] == "not learned"   # no better than the constant control
    assert rows["cab/full"]["f1"][0] == 1.0 and rows["cab/full"]["constant"][0] < 1.0


def test_method_key_prefers_the_readout_row_then_the_bare_name(tmp_path):
    results = controls_results(tmp_path)
    results.methods["cab"] = results.methods["control/constant"]   # a bare row beside the readout row
    assert method_key(results, "cab") == MethodId("cab", "full")
    assert method_key(results, "control/constant") == MethodId("control", "constant")
    with pytest.raises(KeyError, match="no row for method 'hazard'"):
        method_key(results, "hazard")


@pytest.mark.parametrize("greedy, greedy_actions, said", [
    (False, False, "actions and BPT tokens sampled (temperature 1)"),
    (False, True, "actions greedy (argmax), BPT tokens sampled"),
    (True, False, "every token greedy (argmax)"),
])
def test_the_report_says_how_the_actions_were_decoded_from_the_records(tmp_path, greedy, greedy_actions, said):
    episodes = tmp_path / "episodes.jsonl"
    settings = {"greedy": greedy, "greedy_actions": greedy_actions}
    episodes.write_text(json.dumps({"key": "k", "settings": settings}) + "\n")
    assert action_decoding(episodes) == said
    episodes.write_text("")
    with pytest.raises(ValueError, match="episodes.jsonl: expected E2 episode records"):
        action_decoding(episodes)
