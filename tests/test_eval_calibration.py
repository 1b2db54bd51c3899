"""Dev-only calibration: exact theta search, the tie-break order, the frozen calibration.json and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.core.calibration import DEFAULT_L_GRID, calibrate, selection_order, validate_L_grid
from prismatic_cab.eval.core.calibration_file import CalibrationEntry, CalibrationFile
from prismatic_cab.eval.core.metrics import e1_summary, indicators_from_triggers
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers


def spike(T, at, value):
    s = np.zeros(T)
    s[at] = value
    return s


def dev_f1(scores, t_stars, rule):
    ind = indicators_from_triggers([triggers(s, rule) for s in scores], t_stars, ["mine:x"] * len(scores))
    return e1_summary(ind)


def random_dev_bank(seed, n=40, T=120):
    rng = np.random.default_rng(seed)
    scores, t_stars = [], []
    for _ in range(n):
        s = rng.random(T) * 0.3
        t_star = int(rng.integers(0, T)) if rng.random() < 0.6 else None
        if t_star is not None and rng.random() < 0.8:
            s[max(0, t_star - 3):t_star + 3] += rng.random() * 2
        if rng.random() < 0.3:
            s[int(rng.integers(0, T))] += rng.random() * 2  # a spurious spike
        scores.append(s)
        t_stars.append(t_star)
    return scores, t_stars


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_is_exact_against_brute_force(seed):
    scores, t_stars = random_dev_bank(seed)
    grid = (1, 4, 12)
    cal = calibrate(scores, t_stars, "full", L_grid=grid)
    chosen = dev_f1(scores, t_stars, cal.rule)
    assert chosen["f1"] == pytest.approx(cal.dev["f1"]) and chosen["tp"] == cal.dev["tp"]
    assert chosen["fp"] == cal.dev["fp"]
    T = len(scores[0])
    in_window = np.array([np.abs(np.arange(T) - t) <= 20 if t is not None else np.zeros(T, bool) for t in t_stars])
    event = np.array([t is not None for t in t_stars])
    best = 0.0
    for L in grid:  # every value S_t takes on dev (a superset of the candidates) plus midpoints, vectorised
        S = np.stack([aggregate(s, L) for s in scores])
        values = np.unique(S)
        probes = np.concatenate([values, (values[1:] + values[:-1]) / 2])
        fired = S[None] >= probes[:, None, None]                      # (probes, episodes, T)
        tp = (fired & in_window[None]).any(2)[:, event].sum(1)
        fp = fired.any(2)[:, ~event].sum(1)
        f1 = 2 * tp / np.maximum(1, 2 * tp + fp + (event.sum() - tp))
        best = max(best, float(f1.max()))
    assert cal.dev["f1"] == pytest.approx(best)  # nothing on the whole dev range does better
    assert [g["L"] for g in cal.grid] == list(grid)


def test_selection_order_keys():
    def pick(**kw):
        return int(selection_order(np.array(kw["f1"], float), np.array(kw["fc"], float), np.array(kw["L"]),
                                   np.array(kw["theta"], float))[0])
    assert pick(f1=[0.5, 0.6], fc=[0.0, 0.9], L=[1, 40], theta=[9, 1]) == 1  # F1 first
    assert pick(f1=[0.6, 0.6], fc=[0.2, 0.1], L=[1, 40], theta=[9, 1]) == 1  # then lower FC, even at larger L
    assert pick(f1=[0.6, 0.6], fc=[0.1, 0.1], L=[8, 4], theta=[9, 1]) == 1   # then smaller L, even at lower theta
    assert pick(f1=[0.6, 0.6], fc=[0.1, 0.1], L=[4, 4], theta=[1, 9]) == 1   # then larger theta
    assert pick(f1=[0.6, 0.6], fc=[np.nan, np.nan], L=[4, 2], theta=[1, 1]) == 1  # undefined FC: a tie


def tie_bank():
    """Two event episodes (window spikes 2 and 1) and no-event ones at 1.5, 1.5 and 0.

    theta = 1: TP 2, FP 2 -> F1 = 4/6; theta = 2: TP 1, FP 0, FN 1 -> F1 = 2/3: an exact F1 tie
    broken by False Completion (2/3 vs 0).
    """
    T = 60
    scores = [spike(T, 30, 2.0), spike(T, 30, 1.0), spike(T, 10, 1.5), spike(T, 50, 1.5), np.zeros(T)]
    return scores, [30, 30, None, None, None]


def test_exact_f1_tie_is_broken_by_false_completion_then_smaller_L():
    scores, t_stars = tie_bank()
    cal = calibrate(scores, t_stars, "full", L_grid=(2, 1, 4))  # isolated spikes: every L ties exactly
    assert cal.rule == SwitchRule("full", 2.0, 1)
    assert cal.dev["f1"] == 2 / 3 and cal.dev["false_completion"] == 0.0 and cal.dev["fp"] == 0
    at_one = dev_f1(scores, t_stars, SwitchRule("full", 1.0, 1))
    assert at_one["f1"] == cal.dev["f1"] and at_one["false_completion"] > 0  # the tie is real


def test_false_completion_beats_smaller_L_end_to_end():
    # L = 1 ties F1 with L = 2 only by firing on a no-event episode; L = 2 sums two halves of the event.
    T = 80
    scores = [np.r_[np.zeros(30), [1.0, 1.0], np.zeros(48)],   # event at 30: S(L=2) = 2, S(L=1) = 1
              np.r_[np.zeros(30), [1.0, 1.0], np.zeros(48)],
              spike(T, 60, 1.0)]                               # no-event: S = 1 for both L
    cal = calibrate(scores, [31, 31, None], "full", L_grid=(1, 2))
    assert cal.rule.L == 2 and cal.rule.theta == 2.0 and cal.dev["fp"] == 0


def test_calibration_window_edges_are_inclusive_at_delta_and_exclusive_beyond():
    T, t_star, D = 100, 50, 20
    at_edges = calibrate([spike(T, t_star + D, 1.0), spike(T, t_star - D, 1.0), np.zeros(T)],
                         [t_star, t_star, None], "full", L_grid=(1,))
    assert at_edges.rule.theta == 1.0 and at_edges.dev["tp"] == 2 and at_edges.dev["fp"] == 0
    beyond = calibrate([spike(T, t_star + D + 1, 1.0), spike(T, t_star - D - 1, 1.0)], [t_star, t_star], "full",
                       L_grid=(1,))
    assert beyond.rule.theta == 0.0  # a spike at t* +- (Delta + 1) is never a hit; only theta = 0 reaches the window


def test_banks_without_events_or_without_no_event_episodes_still_calibrate():
    T = 40
    only_none = calibrate([spike(T, 5, 1.0), spike(T, 6, 3.0)], [None, None], "binary", L_grid=(1,))
    assert only_none.dev["f1"] == 0.0 and only_none.rule.theta == 3.0 and only_none.dev["fp"] == 1
    only_events = calibrate([spike(T, 5, 1.0), spike(T, 20, 3.0)], [5, 20], "binary", L_grid=(1, 2))
    assert only_events.dev["f1"] == 1.0 and only_events.dev["false_completion"] is None
    assert only_events.rule == SwitchRule("binary", 1.0, 1)


def test_L_grid_validation():
    assert validate_L_grid(DEFAULT_L_GRID) == DEFAULT_L_GRID
    for bad in [(), (0,), (41,), (2, 2), (1.5,), (True,)]:
        with pytest.raises(ValueError, match="L grid"):
            validate_L_grid(bad)
    assert validate_L_grid((60,), delta=30) == (60,)


def make_file():
    cal = calibrate(*tie_bank(), "full", L_grid=(1, 2))
    f = CalibrationFile(delta=20)
    f.add(CalibrationEntry("cab/full", cal.rule, "bpt", 20, "full", cal.dev, cal.grid))
    f.add(CalibrationEntry("binary", SwitchRule("binary", 3.0, 8), "binary", None, None, {}, []))
    return f


def test_calibration_file_roundtrip_and_atomic_write(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    loaded = CalibrationFile.load(path)
    assert loaded.rule_for("cab/full", "bpt", 20, "full") == SwitchRule("full", 2.0, 1)
    assert loaded.rule_for("binary", "binary", None) == SwitchRule("binary", 3.0, 8)
    assert loaded.entry("cab/full").dev["f1"] == 2 / 3
    assert [p.name for p in tmp_path.iterdir()] == ["calibration.json"]  # no temp file left behind
    with pytest.raises(ValueError, match="twice"):
        loaded.add(loaded.entry("binary"))


def test_rule_from_another_method_head_or_K_is_refused(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    f = CalibrationFile.load(path)
    with pytest.raises(KeyError, match=r"calibration\.json.*'methods'.*'cab/after'"):
        f.rule_for("cab/after", "bpt", 20)
    with pytest.raises(ValueError, match=r"calibration\.json: field 'methods\.cab/full\.K' is 20 .* K = 40"):
        f.rule_for("cab/full", "bpt", 40)
    with pytest.raises(ValueError, match=r"calibration\.json: field 'methods\.binary\.head'"):
        f.rule_for("binary", "hazard", None)
    with pytest.raises(ValueError, match=r"methods\.cab/full\.readout"):
        f.rule_for("cab/full", "bpt", 20, "before")


def test_corrupt_calibration_files_name_the_field(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    d = json.loads(path.read_text())
    d["methods"]["binary"]["rule"]["L"] = 0
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"calibration\.json: methods\.binary\.rule: field 'L'"):
        CalibrationFile.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        CalibrationFile.load(path)
    with pytest.raises(FileNotFoundError, match="dev bank"):
        CalibrationFile.load(tmp_path / "missing.json")
