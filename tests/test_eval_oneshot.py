"""One-shot E1, threshold-free step metrics and calibration by the one-shot F1 (issue 17), on hand-built scores.

Each case has a known answer: always-fire wins the paper's F1 (2E / (2E + N)) but its first trigger is at
step 0, so it is premature on every event with t* > Delta; AUROC / AP are compared with their brute-force
definitions on tied scores; the one-shot calibration with a brute-force search over every (theta, L).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.app.config import EvaluateConfig
from prismatic_cab.eval.app.entrypoint import run_evaluation
from prismatic_cab.eval.core.calibration import calibrate
from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.e1 import evaluate_e1, run_e1
from prismatic_cab.eval.core.metrics import (
    DELTA,
    always_fire_f1,
    e1_from_counts,
    fc_to_beat_always_fire,
    oneshot_indicators,
    oneshot_summary,
)
from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
from prismatic_cab.eval.core.step_ranking import PooledSteps, step_metrics, window_labels
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers

T = 200


def bank(split: str, t_stars: list[int | None], score_fn, method: str = "det") -> list[ScoreRecord]:
    return [ScoreRecord(method, f"{split}-{i}", "mine:oak_log", t, score_fn(i, t)) for i, t in enumerate(t_stars)]


def test_always_fire_gets_the_paper_floor_but_is_premature_on_every_event_past_delta(tmp_path):
    t_stars = [10, 15, 60, 90, 120, 150, None, None, None]     # 6 events (2 with t* <= Delta), 3 without
    const = lambda i, t: np.ones(T)  # noqa: E731
    res = run_e1(bank("dev", t_stars, const), bank("test", t_stars, const), tmp_path, bootstrap=50)
    m = res["methods"]["det"]["test"]
    assert m["f1"] == pytest.approx(2 * 6 / (2 * 6 + 3)) == pytest.approx(res["always_fire_f1"])
    assert m["false_completion"] == 1.0
    assert m["oneshot"] == {"tp": 2, "fn": 4, "fp": 3, "tn": 0, "premature": 4, "late": 0,
                            "precision": 2 / 5, "recall": 2 / 6, "f1": 4 / 11}
    assert m["step_auroc"] == 0.5                              # a constant score ranks nothing
    assert m["step_ap"] == pytest.approx(m["step_base_rate"])  # AP of a constant = the base rate
    table = (tmp_path / "table.md").read_text()
    assert "Always-fire F1 on this bank: 80.0" in table and "| 4/6 |" in table


def test_a_detector_firing_early_on_half_the_events_is_premature_there():
    t_stars = [100, 100, 100, 100, None, None]
    def score(i, t):
        s = np.zeros(T)
        if t is not None:
            s[t] = 1.0
            if i % 2 == 0:
                s[30] = 1.0        # fires 70 steps early on episodes 0 and 2
        return s
    recs = bank("test", t_stars, score)
    rule = SwitchRule("score", 1.0, 1)
    fired = [triggers(r.scores, rule) for r in recs]
    o = oneshot_summary(oneshot_indicators(fired, t_stars, ["mine:oak_log"] * 6))
    assert (o["tp"], o["premature"], o["late"], o["fp"], o["tn"]) == (2, 2, 0, 0, 2)
    late = oneshot_summary(oneshot_indicators([np.zeros(T, bool)] * 2, [100, None], ["mine:oak_log"] * 2))
    assert (late["late"], late["fn"], late["tn"]) == (1, 1, 1)  # no trigger at all: late, and TN without event
    edge = [np.eye(T, dtype=bool)[k] for k in (80, 79, 120, 121)]  # window [80, 120] inclusive
    assert oneshot_indicators(edge, [100] * 4, ["a:b"] * 4).outcome.tolist() == ["tp", "premature", "tp", "late"]
    assert always_fire_f1(4, 6) == pytest.approx(8 / 10)


def test_the_false_completion_bound_decides_whether_f1_beats_always_fire():
    """Every count table of small banks: F1 above always-fire's exactly when FC is below (recall - p) / (1 - p)."""
    checked = 0
    for events in range(1, 8):
        for none in range(1, 8):
            for tp in range(events + 1):
                for fp in range(none + 1):
                    recall, fc = tp / events, fp / none
                    f1 = float(e1_from_counts(tp, events - tp, fp, none - fp)["f1"])
                    bound = fc_to_beat_always_fire(recall, events, events + none)
                    floor = always_fire_f1(events, events + none)
                    if abs(fc - bound) > 1e-9:   # on the bound itself the two F1s tie
                        assert (f1 > floor) == (fc < bound), (tp, events, fp, none)
                    else:
                        assert f1 == pytest.approx(floor)
                    checked += 1
    assert checked > 1000
    assert fc_to_beat_always_fire(0.774, 31, 48) == pytest.approx((0.774 - 31 / 48) / (17 / 48))   # ~0.36
    assert fc_to_beat_always_fire(0.5, 4, 4) is None   # no episode without an event: no False Completion at all


def brute_auroc_ap(scores, labels):
    s, y = np.concatenate(scores), np.concatenate(labels)
    pos, neg = s[y], s[~y]
    auroc = ((pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()) / (pos.size * neg.size)
    ap, previous = 0.0, 0.0
    for threshold in np.unique(s)[::-1]:          # every distinct score, all ties entering together
        chosen = s >= threshold
        recall = (chosen & y).sum() / y.sum()
        ap += (recall - previous) * (chosen & y).sum() / chosen.sum()
        previous = recall
    return auroc, ap


@pytest.mark.parametrize("seed", range(3))
def test_step_auroc_and_ap_match_brute_force_with_ties(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        scores = [rng.integers(0, 4, size=int(rng.integers(5, 50))).astype(float) for _ in range(4)]  # many ties
        t_stars = [None if rng.random() < 0.3 else int(rng.integers(0, len(s))) for s in scores]
        labels = [window_labels(len(s), t, 3) for s, t in zip(scores, t_stars)]
        y = np.concatenate(labels)
        if y.all() or not y.any():
            continue
        got = step_metrics(scores, t_stars, 3)
        auroc, ap = brute_auroc_ap(scores, labels)
        assert got["auroc"] == pytest.approx(auroc, abs=1e-12) and got["ap"] == pytest.approx(ap, abs=1e-12)
        # a bootstrap replicate = episodes repeated: weights 2 on episode 0 equal the bank with it twice
        pooled = PooledSteps.from_streams(scores, t_stars, 3)
        twice = pooled.metrics(np.array([[2.0, 1.0, 1.0, 1.0]]))
        auroc2, ap2 = brute_auroc_ap(scores + scores[:1], labels + labels[:1])
        assert twice["auroc"][0] == pytest.approx(auroc2, abs=1e-12) and twice["ap"][0] == pytest.approx(ap2, abs=1e-12)


def test_step_metrics_are_undefined_without_positives():
    got = step_metrics([np.arange(5.0)], [None])
    assert np.isnan(got["auroc"]) and np.isnan(got["ap"])


@pytest.mark.parametrize("seed", range(4))
def test_calibrate_by_oneshot_f1_is_the_brute_force_optimum_over_every_theta_and_L(seed):
    rng = np.random.default_rng(seed)
    grid, delta = (1, 2, 4), 5
    for _ in range(25):
        n = int(rng.integers(1, 7))
        scores = [rng.integers(0, 5, size=int(rng.integers(5, 70))).astype(float) * 0.25 for _ in range(n)]
        t_stars = [None if rng.random() < 0.4 else int(rng.integers(0, len(s))) for s in scores]
        cal = calibrate(scores, t_stars, "score", L_grid=grid, delta=delta, criterion="oneshot_f1")
        best = None
        for L in grid:
            for theta in np.unique(np.concatenate([aggregate(s, L) for s in scores])):
                rule = SwitchRule("score", float(theta), L)
                o = oneshot_summary(oneshot_indicators([triggers(s, rule) for s in scores], t_stars, ["a:b"] * n,
                                                       delta))
                fc = float(np.nan_to_num(e1_from_counts(o["tp"], o["fn"], o["fp"], o["tn"])["false_completion"]))
                key = (-o["f1"], fc, L, -float(theta))   # F1 > lower False Completion > smaller L > larger theta
                if best is None or key < best[0]:
                    best = (key, L, float(theta))
        assert (cal.rule.L, cal.rule.theta) == (best[1], best[2])


def test_oneshot_calibration_beats_always_fire_and_is_recorded_and_enforced(tmp_path):
    t_stars = [40, 60, 80, 100, 120, 140, None, None]
    def score(i, t):     # a bump inside the window, and a lower one long before it: the paper's rule fires early
        s = np.full(T, 0.1)
        if t is not None:
            s[t - 30] = 0.5
            s[t] = 1.0
        return s
    dev, test = bank("dev", t_stars, score), bank("test", t_stars, score)
    paper = run_e1(dev, test, tmp_path / "f1", bootstrap=50)["methods"]["det"]
    one = run_e1(dev, test, tmp_path / "os", bootstrap=50, calibrate_by="oneshot_f1")["methods"]["det"]
    assert one["test"]["oneshot"]["f1"] == 1.0 and one["test"]["f1"] == 1.0
    assert paper["test"]["oneshot"]["f1"] <= one["test"]["oneshot"]["f1"]
    saved = json.loads((tmp_path / "os" / "calibration.json").read_text())
    assert saved["criterion"] == "oneshot_f1" and saved["version"] == 3
    dev_metrics = saved["methods"]["det"]["dev"]
    assert {"oneshot", "step_auroc", "step_ap"} <= set(dev_metrics) and len(dev_metrics["ci"]["step_ap"]) == 2
    assert json.loads((tmp_path / "f1" / "calibration.json").read_text())["criterion"] == "f1"
    with pytest.raises(ValueError, match="criterion' is 'oneshot_f1' but this run has --calibrate_by f1"):
        evaluate_e1(test, tmp_path / "os" / "calibration.json", bootstrap=10, calibrate_by="f1")
    # the CLI path refuses before writing anything
    write_scores(tmp_path / "test.jsonl", test)
    out = tmp_path / "reuse"
    cfg = EvaluateConfig(mode="e1", out=str(out), test_scores=str(tmp_path / "test.jsonl"),
                         calibration=str(tmp_path / "os" / "calibration.json"), bootstrap=10, calibrate_by="f1")
    with pytest.raises(ValueError, match="--calibrate_by f1"):
        run_evaluation(cfg)
    assert not (out / "results.json").exists()
    cfg.calibrate_by = "oneshot_f1"
    assert run_evaluation(cfg)["methods"]["det"] == 1.0


def test_a_version_1_calibration_file_reads_as_the_papers_f1(tmp_path):
    run_e1(bank("dev", [50, None], lambda i, t: np.ones(T)), bank("test", [50, None], lambda i, t: np.ones(T)),
           tmp_path, bootstrap=10)
    d = json.loads((tmp_path / "calibration.json").read_text())
    d["version"] = 1
    del d["criterion"]
    (tmp_path / "old.json").write_text(json.dumps(d))
    assert CalibrationFile.load(tmp_path / "old.json").criterion == "f1"
    d["version"] = 2
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="field 'criterion' is None"):
        CalibrationFile.load(tmp_path / "bad.json")


def test_delta_is_the_e1_window():
    assert DELTA == 20
    assert window_labels(100, 50).nonzero()[0].tolist() == list(range(30, 71))
