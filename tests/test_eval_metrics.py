"""E1/E2 metrics on hand-built episodes with known answers, and the paper's mean-cancellation case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prismatic_cab.completion import BPTVocab
from prismatic_cab.eval.core.metrics import (
    DELTA,
    GROUPS,
    E1Indicators,
    e1_from_counts,
    e1_summary,
    e2_from_counts,
    e2_indicators,
    episode_indicators,
    group_f1,
    indicators_from_triggers,
    r_worst,
    task_group,
    window_bounds,
)
from prismatic_cab.eval.core.switching import SwitchRule, first_trigger


def fired_at(T, *steps):
    f = np.zeros(T, dtype=bool)
    f[list(steps)] = True
    return f


@pytest.mark.parametrize("offset, hit", [(-DELTA, True), (DELTA, True), (-DELTA - 1, False), (DELTA + 1, False),
                                         (0, True)])
def test_window_edges_are_inclusive(offset, hit):
    t_star = 100
    assert episode_indicators(fired_at(300, t_star + offset), t_star) == (True, True, hit)


def test_window_is_clipped_to_the_episode():
    assert window_bounds(5, 50) == (0, 25)
    assert window_bounds(45, 50) == (25, 49)
    assert episode_indicators(fired_at(50, 0), 5) == (True, True, True)
    assert episode_indicators(fired_at(50, 49), 45) == (True, True, True)
    with pytest.raises(ValueError, match="outside"):
        window_bounds(50, 50)


def test_confusion_counts_and_rates_on_a_hand_built_bank():
    T = 200
    fired = [fired_at(T, 50), fired_at(T, 150), fired_at(T), fired_at(T, 10), fired_at(T), fired_at(T)]
    t_stars = [55, 60, 70, None, None, None]  # TP, FN (trigger outside window), FN (none), FP, TN, TN
    ind = indicators_from_triggers(fired, t_stars, ["mine:a", "mine:a", "craft:b", "craft:b", "mine:a", "craft:b"])
    s = e1_summary(ind)
    assert (s["tp"], s["fn"], s["fp"], s["tn"]) == (1, 2, 1, 2)
    assert s["precision"] == pytest.approx(1 / 2)
    assert s["recall"] == pytest.approx(1 / 3)
    assert s["f1"] == pytest.approx(2 * 0.5 * (1 / 3) / (0.5 + 1 / 3))
    assert s["false_completion"] == pytest.approx(1 / 3)
    assert s["group_f1"] == {"craft": 0.0, "mine": pytest.approx(2 / 3)}  # combat/smelt absent, not 0


def test_zero_denominators_are_documented_values():
    r = e1_from_counts(0, 0, 0, 0)
    assert r["precision"] == r["recall"] == r["f1"] == 0.0 and math.isnan(r["false_completion"])
    # event-only bank: false completion undefined, no crash
    ind = indicators_from_triggers([fired_at(60, 30)], [30], ["smelt:x"])
    s = e1_summary(ind)
    assert s["f1"] == 1.0 and math.isnan(s["false_completion"])
    # no-event-only bank: F1 is 0, false completion defined
    ind = indicators_from_triggers([fired_at(60, 3), fired_at(60)], [None, None], ["combat:c", "combat:c"])
    s = e1_summary(ind)
    assert (s["tp"], s["fp"], s["tn"]) == (0, 1, 1) and s["f1"] == 0.0 and s["false_completion"] == 0.5


def test_counts_broadcast_for_the_bootstrap():
    tp = np.array([[1, 2], [0, 3]])
    out = e1_from_counts(tp, 1, 1, np.array([0, 1]))
    assert out["f1"].shape == (2, 2)
    assert out["f1"][0, 1] == pytest.approx(4 / 6)


def test_indicators_reject_inconsistent_arrays():
    with pytest.raises(ValueError, match="no-event"):
        E1Indicators(np.array([False]), np.array([True]), np.array([True]), np.array(["mine:a"]))
    with pytest.raises(ValueError, match="shape"):
        E1Indicators(np.array([False, True]), np.array([True]), np.array([False]), np.array(["mine:a"]))
    with pytest.raises(ValueError, match="group:target"):
        task_group("oak_log")


def test_r_worst_over_groups_present_for_all_methods():
    g = {"A": {"craft": 0.9, "mine": 0.5, "smelt": 0.1},
         "B": {"craft": 0.6, "mine": 0.8},
         "C": {"craft": 0.7, "mine": 0.7}}
    r = r_worst(g)  # smelt is missing for B and C, so it is not compared
    assert r == {"A": pytest.approx(0.3), "B": pytest.approx(0.3), "C": pytest.approx(0.2)}
    assert math.isnan(r_worst({"A": {"craft": 1.0}, "B": {"mine": 1.0}})["A"])
    assert r_worst({"A": {"mine": 0.4}}) == {"A": 0.0}


def test_groups_keep_table_order():
    assert GROUPS == ("craft", "combat", "mine", "smelt")
    from prismatic_cab.data.tasks import GROUPS as DATA_GROUPS
    assert GROUPS == DATA_GROUPS
    ind = indicators_from_triggers([fired_at(5)] * 3, [None] * 3, ["smelt:x", "craft:y", "mine:z"])
    assert list(group_f1(ind)) == ["craft", "mine", "smelt"]


def test_mean_cancellation_full_kernel_vs_point_estimate():
    """Appendix 'Polarity Shift': half the mass far-Before, half far-After (|d| = K)."""
    K = 20
    vocab = BPTVocab(K)
    p = np.zeros(vocab.size)
    far_before, far_after = 0, vocab.ow_id - 1  # Before[9] (centre -18) and After[9] (centre +18)
    p[far_before] = p[far_after] = 0.5
    s_full = float(vocab.score(p, "full"))
    mean_d = float(p @ vocab.centers())
    s_point = max(0.0, K - abs(mean_d))  # the signed-distance baseline's proximity of the mean
    assert mean_d == 0.0 and s_point == K  # the point estimate sits at the boundary
    assert s_full == pytest.approx(2.0)  # only the bin-centre residue K - 18, i.e. 10% of the maximum
    assert s_full <= 0.1 * float(vocab.weights("full").max())
    # mass exactly at |d| >= K (OW) gives the proposition's s_post = 0
    q = np.zeros(vocab.size)
    q[vocab.ow_id] = 1.0
    assert float(vocab.score(q, "full")) == 0.0
    # through the wrapper: over L steps of this belief, a rule at half the maximal evidence never fires on
    # the posterior readout but fires on the point estimate's proximity (a false completion)
    L = 8
    rule_full = SwitchRule("full", 0.5 * K * L, L)
    rule_point = SwitchRule("signed_distance", 0.5 * K * L, L)
    assert first_trigger(np.full(40, s_full), rule_full) is None
    assert first_trigger(np.full(40, s_point), rule_point) == L // 2 - 1  # S = K * (t + 1) >= K * L / 2
    # a single-sided kernel sees only half the ambiguity; constant sees all in-window mass
    assert float(vocab.score(p, "before")) == pytest.approx(1.0)
    assert float(vocab.score(p, "constant")) == pytest.approx(1.0)


def e2(tasks, first, switch, success, t_star="closed-loop"):
    """An E2 record; a composite's offline t* defaults to its closed-loop first success of sub-task 1."""
    rec = {"tasks": tasks, "first_success": first, "switch_step": switch, "success": success}
    if len(tasks) > 1:
        rec["t_star"] = first[0] if t_star == "closed-loop" else t_star
    return rec


def test_e2_rates_on_hand_built_episodes():
    recs = [
        e2(["mine:oak_log"], [100], None, True),
        e2(["mine:oak_log"], [None], None, False),
        e2(["mine:oak_log", "craft:crafting_table"], [100, 300], 100 + DELTA, True),     # hit (edge)
        e2(["mine:oak_log", "craft:crafting_table"], [100, None], 100 - DELTA - 1, False),  # premature
        e2(["mine:oak_log", "craft:crafting_table"], [100, None], 100 + DELTA + 1, False),  # overrun
        e2(["mine:oak_log", "craft:crafting_table"], [100, None], None, False),            # overrun: never
        e2(["mine:oak_log", "craft:crafting_table"], [None, None], 50, False),             # no t*: untimed
        # switched at 50, before sub-task 1 was done, which then never succeeded: premature by the offline t*
        e2(["mine:oak_log", "craft:crafting_table"], [None, None], 50, False, t_star=100),
        # sub-task 1 succeeded in closed loop but not in its switching-OFF reference: SR_{2|1} counts it, timing not
        e2(["mine:oak_log", "craft:crafting_table"], [40, 90], 40, True, t_star=None),
    ]
    ind = e2_indicators(recs)
    r = {k: float(v) for k, v in e2_from_counts(ind.counts()).items()}
    assert r["single_sr"] == 0.5
    assert r["composite_sr"] == pytest.approx(2 / 7)
    assert r["sr2_given_1"] == pytest.approx(2 / 5)
    assert (r["hit"], r["premature"], r["overrun"]) == (0.2, 0.4, 0.4)
    with pytest.raises(ValueError, match="missing field 't_star'"):
        e2_indicators([{k: v for k, v in recs[2].items() if k != "t_star"}])
    assert list(ind.strata[:3]) == ["mine:oak_log", "mine:oak_log", "mine:oak_log>craft:crafting_table"]
    # a single-task-only run: composite rates are undefined (NaN), no crash
    r1 = e2_from_counts(e2_indicators(recs[:2]).counts())
    assert float(r1["single_sr"]) == 0.5 and math.isnan(float(r1["composite_sr"])) and math.isnan(float(r1["hit"]))
    with pytest.raises(ValueError, match="first_success"):
        e2_indicators([e2(["a:b", "c:d"], [1], None, False)])
    with pytest.raises(ValueError, match="missing field 'success'"):
        e2_indicators([{"tasks": ["a:b"], "first_success": [1], "switch_step": None}])
