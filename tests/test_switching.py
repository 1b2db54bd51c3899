"""CaB-When wrapper: aggregation at the episode start, offline/online agreement, hold, restart, rule I/O."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.eval.core.switching import Switcher, SwitchRule, aggregate, first_trigger, triggers


def direct_sums(s, L):
    return np.array([sum(s[max(0, t - L + 1):t + 1]) for t in range(len(s))])


@pytest.mark.parametrize("L", [1, 2, 3, 7, 50])
def test_aggregate_is_the_causal_window_sum_with_a_short_start(L):
    s = np.random.default_rng(L).random(40)
    np.testing.assert_allclose(aggregate(s, L), direct_sums(s, L), rtol=0, atol=1e-12)
    assert aggregate(s, L)[0] == s[0]  # first step: the sum of what exists


def test_aggregate_exact_on_integers_and_start():
    s = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert aggregate(s, 3).tolist() == [1.0, 3.0, 6.0, 9.0, 12.0]
    assert aggregate(s, 1).tolist() == s.tolist()


def test_aggregate_rejects_bad_input():
    with pytest.raises(ValueError, match="L must be"):
        aggregate(np.ones(3), 0)
    with pytest.raises(ValueError, match="finite"):
        aggregate(np.array([0.0, np.nan]), 2)
    with pytest.raises(ValueError, match="1-D"):
        aggregate(np.ones((2, 2)), 2)


def test_triggers_fire_at_theta_inclusive():
    s = np.array([0.0, 0.5, 0.5, 0.0, 0.0])
    rule = SwitchRule("binary", theta=1.0, L=2)
    assert triggers(s, rule).tolist() == [False, False, True, False, False]
    assert first_trigger(s, rule) == 2
    assert first_trigger(s, SwitchRule("binary", theta=1.0001, L=2)) is None


def run_switcher(rule, s, n):
    sw = Switcher(rule, n)
    fired = [sw.update(float(x)) for x in s]
    return sw, fired


@pytest.mark.parametrize("seed", range(20))
def test_switcher_first_trigger_matches_offline(seed):
    rng = np.random.default_rng(seed)
    s = rng.random(200) * rng.choice([0.1, 1.0, 20.0])
    L = int(rng.integers(1, 41))
    S = aggregate(s, L)
    theta = float(rng.choice(S))  # a value that is hit exactly: ties must agree bit for bit
    rule = SwitchRule("full", theta, L)
    sw, fired = run_switcher(rule, s, 2)
    ft = first_trigger(s, rule)
    assert (sw.switch_steps[0] if sw.switch_steps else None) == ft
    assert sum(fired) == len(sw.switch_steps) <= 1


def test_switcher_restarts_the_window_after_a_switch():
    # L=3, theta=3: a trigger at step 2; the old scores must not count for the next sub-instruction
    s = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    sw, fired = run_switcher(SwitchRule("full", 3.0, 3), s, 3)
    assert sw.switch_steps == [2, 5]  # without restart the second trigger would be at step 3
    assert sw.active == 2
    assert fired == [False, False, True, False, False, True, False]


def test_switcher_hold_blocks_triggers_for_H_steps():
    s = [5.0] * 10
    sw, _ = run_switcher(SwitchRule("full", 1.0, 1, H=3), s, 4)
    assert sw.switch_steps == [0, 4, 8]  # steps 1-3 and 5-7 are held
    sw, _ = run_switcher(SwitchRule("full", 1.0, 1, H=0), s, 4)
    assert sw.switch_steps == [0, 1, 2]


def test_hold_steps_enter_the_restarted_window():
    # L=4, theta=4, H=2: after the trigger at step 3 the held steps 4,5 still count, so step 7 fires.
    s = [1.0] * 12
    sw, _ = run_switcher(SwitchRule("full", 4.0, 4, H=2), s, 3)
    assert sw.switch_steps == [3, 7]


def test_switcher_caps_at_the_last_subinstruction():
    sw, fired = run_switcher(SwitchRule("full", 0.0, 1), [1.0] * 5, 2)
    assert sw.active == 1 and sw.switch_steps == [0] and fired.count(True) == 1
    single, fired = run_switcher(SwitchRule("full", 0.0, 1), [1.0] * 5, 1)
    assert single.active == 0 and not any(fired)
    assert single.step == 4


def test_rule_validation_and_json_roundtrip():
    rule = SwitchRule("signed_distance", 12.5, 8, 2)
    assert SwitchRule.from_json(rule.to_json(), "x.json") == rule
    assert SwitchRule.from_json({"kernel": "full", "theta": 3, "L": 4}, "x").H == 0
    for bad, msg in [(dict(kernel="nope", theta=1.0, L=1), "kernel"), (dict(kernel="full", theta=float("inf"), L=1),
                     "theta"), (dict(kernel="full", theta=1.0, L=0), "L"), (dict(kernel="full", theta=1.0, L=2.5), "L"),
                     (dict(kernel="full", theta=1.0, L=1, H=-1), "H"), (dict(kernel="full", theta=True, L=1), "theta")]:
        with pytest.raises(ValueError, match=msg):
            SwitchRule(**bad)
    with pytest.raises(ValueError, match=r"cal\.json: field 'theta'"):
        SwitchRule.from_json({"kernel": "full", "theta": "high", "L": 4}, "cal.json")
    with pytest.raises(ValueError, match=r"cal\.json: .*missing field 'L'"):
        SwitchRule.from_json({"kernel": "full", "theta": 1.0}, "cal.json")
    with pytest.raises(ValueError, match=r"cal\.json: unknown"):
        SwitchRule.from_json({"kernel": "full", "theta": 1.0, "L": 1, "extra": 1}, "cal.json")
