"""Hierarchical bootstrap: per-task counts fixed, seeded, paired across methods, ~95% coverage, speed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from prismatic_cab.eval.core.bootstrap import (
    bootstrap_e1,
    e1_metric_arrays,
    format_pm,
    percentile_ci,
    replicate_weights,
)
from prismatic_cab.eval.core.metrics import E1Indicators, e1_summary, r_worst


def test_weights_keep_every_task_count_fixed_and_stay_inside_the_task():
    strata = np.array(["a"] * 3 + ["b"] * 5 + ["a"] * 2, dtype=object)
    w = replicate_weights(strata, 400, seed=1)
    assert w.shape == (400, 10)
    np.testing.assert_array_equal(w[:, strata == "a"].sum(1), 5)
    np.testing.assert_array_equal(w[:, strata == "b"].sum(1), 5)
    assert (w >= 0).all() and w.max() > 1  # with replacement
    np.testing.assert_array_equal(w, replicate_weights(strata, 400, seed=1))
    assert not np.array_equal(w, replicate_weights(strata, 400, seed=2))


def random_bank(rng, n_tasks=8, per_task=20, p_event=0.6):
    groups = ["craft", "combat", "mine", "smelt"]
    tasks = np.array([f"{groups[k % 4]}:t{k}" for k in range(n_tasks) for _ in range(per_task)], dtype=object)
    ev = rng.random(tasks.size) < p_event
    return tasks, ev


def random_method(rng, tasks, ev, p_trigger=0.7, p_hit=0.8):
    anyt = rng.random(tasks.size) < p_trigger
    return E1Indicators(ev, anyt, ev & anyt & (rng.random(tasks.size) < p_hit), tasks)


def test_point_estimates_match_the_metrics_module():
    rng = np.random.default_rng(0)
    tasks, ev = random_bank(rng)
    inds = {m: random_method(rng, tasks, ev) for m in ("cab/full", "binary", "hazard")}
    res = bootstrap_e1(inds, 50, seed=0, reference="cab/full")
    summaries = {m: e1_summary(i) for m, i in inds.items()}
    regret = r_worst({m: s["group_f1"] for m, s in summaries.items()})
    for m, s in summaries.items():
        p = res["methods"][m]["point"]
        for k in ("precision", "recall", "f1", "false_completion"):
            assert p[k] == pytest.approx(s[k])
        assert p["group_f1"] == pytest.approx(s["group_f1"])
        assert p["r_worst"] == pytest.approx(regret[m])
        lo, hi = res["methods"][m]["ci"]["f1"]
        assert 0.0 <= lo <= hi <= 1.0
    d = res["paired"]["cab/full - binary"]["f1"]["diff"]
    assert d == pytest.approx(summaries["cab/full"]["f1"] - summaries["binary"]["f1"])
    assert set(res["paired"]) == {"cab/full - binary", "cab/full - hazard"}


def test_methods_share_the_resampled_episodes():
    rng = np.random.default_rng(1)
    tasks, ev = random_bank(rng)
    a = random_method(rng, tasks, ev)
    res = bootstrap_e1({"a": a, "a_copy": a}, 200, seed=0, reference="a")
    pair = res["paired"]["a - a_copy"]
    assert pair["f1"]["ci"] == [0.0, 0.0] and pair["r_worst"]["ci"] == [0.0, 0.0]
    # and the replicate metrics are the ones of the indicator arrays under each weighting
    w = replicate_weights(tasks, 3, seed=5)
    arr = e1_metric_arrays({"a": a}, w)
    idx = np.repeat(np.arange(tasks.size), w[0].astype(int))
    sub = E1Indicators(a.has_event[idx], a.has_any_trigger[idx], a.hit_in_window[idx], a.tasks[idx])
    assert arr["f1"][0, 0] == pytest.approx(e1_summary(sub)["f1"])


def test_misaligned_banks_are_refused():
    rng = np.random.default_rng(2)
    tasks, ev = random_bank(rng)
    a = random_method(rng, tasks, ev)
    b = E1Indicators(a.has_event[::-1], a.has_any_trigger[::-1], a.hit_in_window[::-1], a.tasks[::-1])
    with pytest.raises(ValueError, match="same bank"):
        bootstrap_e1({"a": a, "b": b}, 10)
    with pytest.raises(ValueError, match="reference"):
        bootstrap_e1({"a": a}, 10, reference="zzz")


def test_coverage_on_a_synthetic_bernoulli_bank():
    """~95% of 200 seeded banks: the percentile CI covers the true False Completion and recall."""
    p_false = np.linspace(0.1, 0.5, 10)  # per-task false-trigger probability on no-event episodes
    p_hit = np.linspace(0.5, 0.9, 10)    # per-task hit probability on event episodes
    per_task = 40
    tasks = np.repeat([f"mine:t{k}" for k in range(10)], 2 * per_task).astype(object)
    ev = np.tile(np.r_[np.ones(per_task, bool), np.zeros(per_task, bool)], 10)
    pf, ph = np.repeat(p_false, 2 * per_task), np.repeat(p_hit, 2 * per_task)
    covered = {"false_completion": 0, "recall": 0}
    for rep in range(200):
        rng = np.random.default_rng(1000 + rep)
        u = rng.random(tasks.size)
        anyt = np.where(ev, u < ph, u < pf)
        ind = E1Indicators(ev, anyt, ev & anyt, tasks)
        res = bootstrap_e1({"m": ind}, 250, seed=rep)["methods"]["m"]["ci"]
        covered["false_completion"] += res["false_completion"][0] <= p_false.mean() <= res["false_completion"][1]
        covered["recall"] += res["recall"][0] <= p_hit.mean() <= res["recall"][1]
    for k, n in covered.items():
        assert 0.90 <= n / 200 <= 0.99, (k, n)


def test_speed_2000_replicates_3200_episodes_6_methods():
    rng = np.random.default_rng(3)
    tasks, ev = random_bank(rng, n_tasks=64, per_task=50)
    inds = {f"m{i}": random_method(rng, tasks, ev) for i in range(6)}
    t0 = time.perf_counter()
    bootstrap_e1(inds, 2000, seed=0, reference="m0")
    assert time.perf_counter() - t0 < 10.0  # measured ~0.6 s on 2 shared CPU cores


def test_ci_helpers():
    lo, hi = percentile_ci(np.array([[np.nan], [np.nan]]))
    assert np.isnan(lo[0]) and np.isnan(hi[0])
    assert format_pm(0.903, [0.889, 0.917]) == "90.3 ± 1.4"
    assert format_pm(None) == "n/a" and format_pm(float("nan"), [0.1, 0.2]) == "n/a"
    assert format_pm(0.5, [None, None]) == "50.0"
    assert format_pm(2.5, [2.0, 3.0], percent=False, digits=2) == "2.50 ± 0.50"
