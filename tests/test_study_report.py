"""``study/report``, ``study/claims``, ``study/versus_controls``, ``study/targets``: the verdict rule, the lever an
inconclusive claim names, the paired control verdicts and the target readings, through the typed results (no study
run)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.closed_loop.e2_types import E2Entry, E2Results
from prismatic_cab.eval.core.e1 import run_e1
from prismatic_cab.eval.core.metrics import E2_METRICS
from prismatic_cab.eval.core.results import E1Results, MethodId
from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
from prismatic_cab.study.claims import (
    FAILS,
    HOLDS,
    OPEN,
    better,
    claims,
    deciding_lever,
    e1_cell,
    episodes_to_separate,
    method_key,
    paired_episodes_to_decide,
    paired_lever,
    paired_verdict,
    scripted_overrun,
)
from prismatic_cab.study.report import action_decoding, claim_differences, wall_clock
from prismatic_cab.study.runner import StageRecord
from prismatic_cab.study.targets import control_targets, detection_targets, policy_targets
from prismatic_cab.study.versus_controls import learned_status, versus_controls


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


def test_an_inconclusive_comparison_names_the_episodes_that_would_decide_it():
    # half-widths 0.1 + 0.1 against a gap of 0.1: (0.2 / 0.1)^2 = 4x the episodes
    assert episodes_to_separate((0.5, [0.4, 0.6]), (0.6, [0.5, 0.7])) == pytest.approx(4.0)
    assert episodes_to_separate((0.5, [0.4, 0.6]), (0.5, [0.3, 0.7])) is None       # no gap: episodes cannot decide
    assert episodes_to_separate((None, None), (0.5, [0.3, 0.7])) is None
    text = deciding_lever([("a vs b", (0.5, [0.4, 0.6]), (0.6, [0.5, 0.7]), OPEN),
                           ("a vs c", (0.5, [0.4, 0.6]), (0.5, [0.3, 0.7]), OPEN),
                           ("a vs d", (0.9, [0.85, 0.95]), (0.1, [0.0, 0.2]), HOLDS)])
    assert text == "a vs b: gap 10.0 points, about 4.0x the episodes if it held; a vs c: gap 0, more episodes " \
        "cannot decide it"   # a decided comparison names no lever


def test_paired_verdict_rule():
    above, below = {"diff": 0.1, "ci": [0.02, 0.2]}, {"diff": -0.1, "ci": [-0.2, -0.02]}
    assert paired_verdict(above, lower_is_better=False) == HOLDS
    assert paired_verdict(below, lower_is_better=False) == FAILS
    assert paired_verdict(below, lower_is_better=True) == HOLDS
    assert paired_verdict(above, lower_is_better=True) == FAILS
    touching = {"diff": 0.05, "ci": [0.0, 0.1]}   # a CI that reaches 0 is not wholly above it
    assert paired_verdict(touching, lower_is_better=False) == OPEN
    assert paired_verdict({"diff": None, "ci": [None, None]}, lower_is_better=False) == OPEN
    # half-width 0.1 against a difference of 0.05: (0.1 / 0.05)^2 = 4x the episodes
    assert paired_episodes_to_decide({"diff": 0.05, "ci": [-0.05, 0.15]}) == pytest.approx(4.0)
    assert paired_episodes_to_decide({"diff": 0.0, "ci": [-0.1, 0.1]}) is None   # no difference: episodes cannot
    text = paired_lever([("a - b", {"diff": 0.05, "ci": [-0.05, 0.15]}, OPEN), ("a - c", above, HOLDS),
                         ("a - d", {"diff": 0.0, "ci": [0.0, 0.0]}, OPEN)])
    assert text == "a - b: paired difference +5.0 [-5.0, +15.0] points, about 4.0x the episodes if it held; " \
        "a - d: difference 0, more episodes cannot decide it"


CLAIM_ROWS = ("binary", "hazard", "progress", "signed_distance", "cab_when/full", "cab/full", "cab/before", "cab/after")


def claim_scores(worse_rows: tuple[str, ...]) -> dict[str, list[ScoreRecord]]:
    """80 episodes per split, half with an event at t* = 30: every row scores the no-event episodes flat (noise)
    and hits the events with a peak at t*, except 8 events every row misses (flat) and 6 more ``worse_rows`` miss.
    The better and the worse rows' own F1 CIs overlap; the 6 episodes only one of them misses put their paired
    difference clear of 0."""
    out = {}
    for split in ("dev", "test"):
        recs = []
        for i in range(80):
            ep, task, event = f"{split}{i}", ("craft:stick", "mine:oak_log")[i % 2], i < 40
            noise = np.random.default_rng(i).random(60) * 0.1
            hit = noise.copy()
            hit[29:32] = 3.0
            for row in CLAIM_ROWS:
                missed = not event or i < 8 or (row in worse_rows and i < 14)
                recs.append(ScoreRecord(row, ep, task, 30 if event else None, noise if missed else hit))
        out[split] = recs
    return out


def test_claim_differences_take_r_worst_over_every_row_of_the_e1_stage(tmp_path):
    """R_worst's regret is against the best row per group among those evaluated together: bootstrapped here for a
    pair the stage's results lack, it must equal what the stage computed over all its rows."""
    by_split = claim_scores(())
    craft_misses = {14, 16, 18, 20, 22, 24}   # even episodes: craft:stick
    for split, recs in by_split.items():
        for j, r in enumerate(recs):
            i = int(r.episode.removeprefix(split))
            miss = {"cab/after": set(), "cab_when/full": {14, 15, 17, 19}}.get(r.method, craft_misses)
            if i in miss:
                recs[j] = ScoreRecord(r.method, r.episode, r.task, r.t_star, np.random.default_rng(i).random(60) * 0.1)
    write_scores(tmp_path / "scores_test.jsonl", by_split["test"])
    e1 = E1Results.from_json(run_e1(by_split["dev"], by_split["test"], tmp_path, bootstrap=200), "results")
    stage = {k: v for k, v in e1.paired.items() if k.startswith("cab_when/full - ")}
    assert stage and stage["cab_when/full - binary"]["r_worst"]["diff"] != 0
    e1.paired.clear()   # every pair bootstrapped by claim_differences itself
    again = {k: v for k, v in claim_differences(tmp_path, e1).items() if k.startswith("cab_when/full - ")}
    assert len(again) == 5 and again == {k: stage[k] for k in again}


def test_claims_a_and_b_are_judged_by_the_paired_difference_where_the_rows_cis_overlap(tmp_path):
    e2 = E2Results([entry("fs", 1.0, 0.0, 0.0), entry("cd", 0.0, 0.5, 0.0)])
    for worse_rows, verdict in ((("cab/before", "cab/after"), HOLDS), (("cab/full", "cab/before"), FAILS)):
        folder = tmp_path / verdict.replace(" ", "_")
        by_split = claim_scores(worse_rows)
        write_scores(folder / "scores_test.jsonl", by_split["test"])
        e1 = E1Results.from_json(run_e1(by_split["dev"], by_split["test"], folder, bootstrap=200), "results")
        full, after = e1_cell(e1, "cab/full", "f1"), e1_cell(e1, "cab/after", "f1")
        assert full[0] != after[0] and better(full, after, lower_is_better=False) == OPEN   # their own CIs overlap
        paired = claim_differences(folder, e1)
        others = ("binary", "hazard", "progress", "signed_distance", "cab/full")
        assert sorted(paired) == sorted([*(f"cab_when/full - {m}" for m in others),
                                         "cab/full - cab/before", "cab/full - cab/after"])
        b = {c["claim"][:3]: c for c in claims(e1, e2, paired)}["(b)"]
        assert b["verdict"] == verdict, b
        assert "paired cab/full - cab/after" in b["numbers"] and "cab/full - cab/after" not in b["lever"]


def controls_folder(tmp_path):
    """Score records of ``e1_controls``' kinds: a detector that fires at t*, one as flat as the constant control, one
    that reads only the task (events only in craft:stick, always at step 20) whose shuffle within its task is itself,
    their shuffled scores and the constant control."""
    rng = np.random.default_rng(0)
    recs = {"dev": [], "test": []}
    for split in recs:
        for i in range(16):
            task = ("craft:stick", "mine:oak_log")[i % 2]
            t_star = int(rng.integers(10, 40)) if i % 4 else None
            good = rng.random(60) * 0.1
            if t_star is not None:
                good[t_star - 1:t_star + 2] = 3.0
            prior_t = 20 if task == "craft:stick" else None
            prior = np.full(60, 0.05)
            if prior_t is not None:
                prior[prior_t - 1:prior_t + 2] = 3.0
            recs[split].append((f"{split}{i}", task, t_star, good, prior_t, prior))
    by_split = {}
    for split, eps in recs.items():
        shuffled = [eps[(i + 5) % len(eps)][3] for i in range(len(eps))]
        same_task = [eps[(i + 2) % len(eps)][5] for i in range(len(eps))]   # i + 2: the same task, the same scores
        by_split[split] = [ScoreRecord("cab/full", e, t, s, g) for e, t, s, g, *_ in eps] + \
            [ScoreRecord("cab/full/shuffled", e, t, s, sh) for (e, t, s, *_), sh in zip(eps, shuffled)] + \
            [ScoreRecord("control/constant", e, t, s, np.ones(60)) for e, t, s, *_ in eps] + \
            [ScoreRecord(m, e, t, s, np.ones(60)) for m in ("flat/full", "flat/full/shuffled")
             for e, t, s, *_ in eps] + \
            [ScoreRecord("prior/full", e, t, pt, p) for e, t, _, _, pt, p in eps] + \
            [ScoreRecord("prior/full/shuffled", e, t, pt, sh) for (e, t, _, _, pt, *_), sh in zip(eps, same_task)]
    return by_split


def prior_bank(by_split: dict) -> dict:
    """The "prior" rows on their own bank (events only in craft:stick at step 20) with the constant control."""
    out = {}
    for split, recs in by_split.items():
        prior = [r for r in recs if r.method.startswith("prior/")]
        t_of = {r.episode: r.t_star for r in prior}
        out[split] = prior + [ScoreRecord("control/constant", r.episode, r.task, t_of[r.episode], r.scores)
                              for r in recs if r.method == "control/constant"]
    return out


def write_controls(tmp_path, by_split) -> None:
    for split, recs in by_split.items():
        write_scores(tmp_path / f"scores_{split}.jsonl", recs)
    run_e1(by_split["dev"], by_split["test"], tmp_path / "eval", bootstrap=200)


def controls_results(tmp_path) -> E1Results:
    by_split = controls_folder(tmp_path)
    by_split = {k: [r for r in v if not r.method.startswith("prior/")] for k, v in by_split.items()}
    return E1Results.from_json(run_e1(by_split["dev"], by_split["test"], tmp_path, bootstrap=200), "results")


def test_a_method_is_learned_only_when_its_paired_difference_clears_both_controls(tmp_path):
    by_split = controls_folder(tmp_path)
    main = {k: [r for r in v if not r.method.startswith("prior/")] for k, v in by_split.items()}
    write_controls(tmp_path / "main", main)
    rows = versus_controls(tmp_path / "main")
    assert sorted(rows) == ["cab/full", "flat/full"] and rows["cab/full"]["status"] == "learned"
    assert rows["cab/full"]["minus_constant"]["f1"]["ci"][0] > 0 and rows["cab/full"]["f1"][0] == 1.0
    assert rows["flat/full"]["status"] == "not learned"   # no better than the constant control
    assert rows["flat/full"]["minus_constant"]["f1"] == {"diff": 0.0, "ci": [0.0, 0.0]}
    # reads only the task: above the constant control, but its own shuffle is as good -> not learned
    write_controls(tmp_path / "prior", prior_bank(by_split))
    prior = versus_controls(tmp_path / "prior")["prior/full"]
    assert prior["minus_constant"]["f1"]["ci"][0] > 0 and prior["minus_shuffled"]["f1"]["diff"] == 0.0
    assert prior["status"] == "not learned"


def test_the_learned_rule_needs_both_paired_cis_above_zero():
    above, straddles = {"diff": 0.1, "ci": [0.02, 0.2]}, {"diff": 0.05, "ci": [-0.05, 0.15]}
    assert learned_status(above, above) == "learned"
    assert learned_status(straddles, above) == "not learned"   # its own episodes matter, firing everywhere does as well
    assert learned_status(above, straddles) == "not learned"   # beats firing everywhere by a prior its shuffle shares
    assert learned_status({"diff": 0.0, "ci": [0.0, 0.0]}, above) == "not learned"   # a CI touching 0 is not above


def test_the_targets_read_the_goals_off_the_rows(tmp_path):
    results = controls_results(tmp_path)
    detection = {t.what: t for t, _ in detection_targets(results)}
    assert detection["cab/full E1 F1"].met and detection["cab/full E1 F1"].value == 1.0
    assert detection["cab/full False Completion"].met and detection["cab/full False Completion"].goal == "<= 20.0"
    auroc = detection["cab/full step AUROC"]
    assert auroc.met == (auroc.value >= 0.90) and auroc.goal == ">= 0.90"
    rows = {k: {"minus_constant": {"f1": d}} for k, d in (("cab/full", {"diff": 0.2, "ci": [0.05, 0.3]}),
                                                          ("x", {"diff": 0.1, "ci": [-0.02, 0.2]}))}
    for m in ("binary", "hazard", "progress", "signed_distance", "cab_when"):
        results.methods[m] = results.methods["cab/full"]
        rows[m] = rows["x"]
    control = {t.what: t for t, _ in control_targets(results, rows)}
    assert control["cab/full F1 minus constant (paired)"].ci_clears is True
    binary = control["binary F1 minus constant (paired)"]
    assert binary.met and not binary.ci_clears   # above 0 at the point, its CI reaches below
    single = E2Results([E2Entry("cab", "fs", True, {m: None for m in E2_METRICS} | {"single_sr": 0.55}, 96, 96, 0, 0,
                                0, {"single_sr": [0.40, 0.65]})])
    composite = E2Results([entry("cd", 0.1, 0.1, 0.0)])
    policy = {t.what: t for t, _ in policy_targets(composite, single)}
    sr = policy["cab Single-SR (96 episodes)"]
    assert sr.met and sr.ci_clears is False   # 55% >= 50%, but the CI reaches down to 40%
    half = policy["cab Single-SR CI half-width"]
    assert half.value == pytest.approx(0.125) and half.met is False   # +-12.5 points: wider than +-10
    assert policy["cab Composite-SR, CD, learned control"].met is False   # 0 is not > 0
    assert policy["cab_when Composite-SR, CD, learned control"].met is None   # never run: not measured
    # the keys a lever ledger files under (tests/test_study_levers.py checks the repository's ledger against them)
    assert control["binary F1 minus constant (paired)"].key == "binary F1 minus constant"
    assert {t.key for t in policy.values()} == {"cab Single-SR", "cab Single-SR CI half-width", "cab Composite-SR, CD",
                                                "cab_when Composite-SR, CD"}
    assert {t.key for t in detection.values()} == set(detection)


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
