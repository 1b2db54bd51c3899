"""E1 detection and E2 closed-loop metrics (paper, appendix "Evaluation Protocol Details (E1/E2)").

Why per-episode indicators first: every reported number is a ratio of sums of per-episode 0/1
indicators, so the hierarchical bootstrap (``bootstrap``) only has to re-weight episodes and
re-sum -- the frozen calibration never changes an episode's indicators. The formulas below are
written once and accept counts of any shape (a point estimate is the all-ones weighting).

E1 (switching OFF, Delta = 20): per episode ``has_event`` (t* exists), ``has_any_trigger``
(Complete fires anywhere), ``hit_in_window`` (Complete fires at some t with |t - t*| <= Delta,
the window clipped to the episode). TP = event & hit, FN = event & ~hit, FP = ~event & any,
TN = ~event & ~any (an event episode that only triggers outside the window is an FN, not an FP).

One-shot E1 (beside the paper's, never instead): a deployed CaB-When switch acts on its *first*
trigger, so an episode's outcome is read at its first Complete(t) only: TP if it lies in the window,
premature if before t* - Delta, late if after t* + Delta or absent (FN = premature + late); for a
no-event episode FP if it triggers at all, else TN (the same as the paper's). Always-fire, which
wins the paper's F1 on event-rich banks, triggers at step 0 and is premature wherever t* > Delta.

Choices where the paper is silent (written down here):
- precision, recall and F1 are 0 when their denominator is 0 (no trigger / no event / neither);
  F1 is computed as 2TP / (2TP + FP + FN), equal to 2PR/(P+R), exactly tie-comparable in floats.
- False Completion = FP / (FP + TN) is NaN when a bank has no no-event episode (undefined, not
  0: a method cannot be credited for episodes that do not exist). JSON writers turn NaN into null.
- Groups are the ``group`` of ``group:target`` task ids; a group with no episode is absent from
  ``group_f1`` (not 0). R_worst(m) = max_g (max_m' F1_{g,m'} - F1_{g,m}) is taken over the
  groups present for every method evaluated together; NaN if there is none.
- E2 rates are NaN when their denominator is empty (e.g. composite_sr of a single-task run).
  A sub-instruction "succeeds" when its ``first_success`` is not null. Timing uses the first
  sub-instruction of composite episodes, t_hat = switch_step, against the paper's *offline*
  completion time t* = the record's ``t_star`` (the first success of sub-task 1 when the same seed
  is rolled out with switching OFF; ``e2`` runs those references), over the episodes where that t*
  is defined: hit |t_hat - t*| <= Delta, premature t_hat < t* - Delta, overrun t_hat > t* + Delta or
  no switch. Not the closed-loop first_success[0]: a switch before sub-task 1 is done usually stops
  it from ever succeeding, so a closed-loop t* would drop exactly the premature episodes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

DELTA = 20
#: the paper's task groups, in Table 1's column order (Cr/Co/Mi/Sm); same as ``data.tasks.GROUPS``.
GROUPS: tuple[str, ...] = ("craft", "combat", "mine", "smelt")
E1_METRICS: tuple[str, ...] = ("precision", "recall", "f1", "false_completion")
E2_METRICS: tuple[str, ...] = ("single_sr", "composite_sr", "sr2_given_1", "premature", "overrun", "hit")


def nan_to_none(x) -> float | None:
    """JSON-safe float: NaN (an undefined rate) -> None, written as null; the one such helper of ``eval``."""
    x = float(x)
    return None if np.isnan(x) else x


def task_group(task: str) -> str:
    """``craft`` from ``craft:crafting_table`` (task ids are ``group:target``)."""
    group, sep, target = str(task).partition(":")
    if not sep or not group or not target:
        raise ValueError(f"task id {task!r} is not of the form 'group:target'")
    return group


def _groups_of(tasks: np.ndarray) -> np.ndarray:
    unique, inverse = np.unique(np.asarray(tasks, dtype=str), return_inverse=True)
    return np.array([task_group(t) for t in unique], dtype=object)[inverse.reshape(-1)]


def window_bounds(t_star: int, length: int, delta: int = DELTA) -> tuple[int, int]:
    """Inclusive [lo, hi] of the tolerance window |t - t*| <= delta, clipped to steps [0, length)."""
    if not 0 <= t_star < length:
        raise ValueError(f"t* = {t_star} outside the episode's steps [0, {length})")
    return max(0, t_star - delta), min(length - 1, t_star + delta)


# ----------------------------------------------------------------------------------------- E1
@dataclass(frozen=True)
class E1Indicators:
    """Per-episode E1 indicators of one method on one bank (episode order shared by all methods)."""

    has_event: np.ndarray        # (N,) bool
    has_any_trigger: np.ndarray  # (N,) bool
    hit_in_window: np.ndarray    # (N,) bool, False for no-event episodes
    tasks: np.ndarray            # (N,) str, "group:target"

    def __post_init__(self) -> None:
        n = len(self.tasks)
        for name in ("has_event", "has_any_trigger", "hit_in_window"):
            a = np.asarray(getattr(self, name), dtype=bool)
            if a.shape != (n,):
                raise ValueError(f"E1Indicators.{name} has shape {a.shape}, expected ({n},)")
            object.__setattr__(self, name, a)
        object.__setattr__(self, "tasks", np.asarray(self.tasks, dtype=object))
        if np.any(self.hit_in_window & ~self.has_event):
            raise ValueError("E1Indicators: hit_in_window is set on a no-event episode")
        if np.any(self.hit_in_window & ~self.has_any_trigger):
            raise ValueError("E1Indicators: hit_in_window without has_any_trigger")

    @property
    def groups(self) -> np.ndarray:
        """(N,) group of each episode's task."""
        return _groups_of(self.tasks)

    def outcome_columns(self) -> np.ndarray:
        """(N, 4) float matrix of the TP / FN / FP / TN indicators (what the bootstrap re-sums)."""
        ev, hit, anyt = self.has_event, self.hit_in_window, self.has_any_trigger
        return np.stack([ev & hit, ev & ~hit, ~ev & anyt, ~ev & ~anyt], axis=1).astype(np.float64)


def episode_indicators(fired: np.ndarray, t_star: int | None, delta: int = DELTA) -> tuple[bool, bool, bool]:
    """(has_event, has_any_trigger, hit_in_window) from one episode's Complete(t) array."""
    fired = np.asarray(fired, dtype=bool)
    if fired.ndim != 1 or fired.size == 0:
        raise ValueError(f"expected a non-empty 1-D trigger array, got shape {fired.shape}")
    if t_star is None:
        return False, bool(fired.any()), False
    lo, hi = window_bounds(int(t_star), fired.size, delta)
    return True, bool(fired.any()), bool(fired[lo:hi + 1].any())


def indicators_from_triggers(fired: Sequence[np.ndarray], t_stars: Sequence[int | None], tasks: Sequence[str],
                             delta: int = DELTA) -> E1Indicators:
    """E1Indicators of a bank from each episode's Complete(t) array."""
    if not len(fired) == len(t_stars) == len(tasks):
        raise ValueError(f"{len(fired)} trigger arrays, {len(t_stars)} t* and {len(tasks)} tasks: lengths differ")
    rows = [episode_indicators(f, t, delta) for f, t in zip(fired, t_stars)]
    arr = np.array(rows, dtype=bool).reshape(len(rows), 3)
    return E1Indicators(arr[:, 0], arr[:, 1], arr[:, 2], np.asarray(tasks, dtype=object))


def _ratio(num: np.ndarray, den: np.ndarray, empty: float) -> np.ndarray:
    num, den = np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64)
    out = np.full(np.broadcast(num, den).shape, empty, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


def e1_from_counts(tp, fn, fp, tn) -> dict[str, np.ndarray]:
    """precision, recall, f1, false_completion from counts of any (broadcastable) shape."""
    tp, fn, fp, tn = (np.asarray(x, dtype=np.float64) for x in (tp, fn, fp, tn))
    return {
        "precision": _ratio(tp, tp + fp, 0.0),
        "recall": _ratio(tp, tp + fn, 0.0),
        "f1": _ratio(2.0 * tp, 2.0 * tp + fp + fn, 0.0),
        "false_completion": _ratio(fp, fp + tn, np.nan),
    }


def e1_summary(ind: E1Indicators) -> dict:
    """Point estimates: counts, the four rates and group-wise F1 of one method."""
    tp, fn, fp, tn = ind.outcome_columns().sum(axis=0)
    out = {"tp": int(tp), "fn": int(fn), "fp": int(fp), "tn": int(tn), "n_episodes": len(ind.tasks)}
    out.update({k: float(v) for k, v in e1_from_counts(tp, fn, fp, tn).items()})
    out["group_f1"] = group_f1(ind)
    return out


def present_groups(groups: np.ndarray) -> list[str]:
    """Groups that have episodes: the paper's four in Table 1 order, then any others sorted."""
    have = set(groups.tolist())
    return [g for g in GROUPS if g in have] + sorted(have - set(GROUPS))


def group_f1(ind: E1Indicators) -> dict[str, float]:
    """F1 pooled within each present group (absent groups are not listed)."""
    groups = ind.groups
    cols = ind.outcome_columns()
    out = {}
    for g in present_groups(groups):
        tp, fn, fp, _ = cols[groups == g].sum(axis=0)
        out[g] = float(e1_from_counts(tp, fn, fp, 0.0)["f1"])
    return out


def worst_case_regret(f1: np.ndarray) -> np.ndarray:
    """R_worst per method from F1 of shape (methods, groups, ...): max_g (max_m' F1 - F1)."""
    f1 = np.asarray(f1, dtype=np.float64)
    if f1.ndim < 2:
        raise ValueError(f"expected F1 of shape (methods, groups, ...), got {f1.shape}")
    if f1.shape[1] == 0:
        return np.full((f1.shape[0],) + f1.shape[2:], np.nan)
    return (f1.max(axis=0, keepdims=True) - f1).max(axis=1)


def r_worst(group_f1_by_method: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """R_worst of each method over the groups present for all of them (methods evaluated together)."""
    methods = list(group_f1_by_method)
    common = [g for g in GROUPS + tuple(sorted({g for m in methods for g in group_f1_by_method[m]}))
              if all(g in group_f1_by_method[m] for m in methods)]
    common = list(dict.fromkeys(common))
    table = np.array([[group_f1_by_method[m][g] for g in common] for m in methods], dtype=np.float64)
    regret = worst_case_regret(table.reshape(len(methods), len(common)))
    return {m: float(r) for m, r in zip(methods, regret)}


# ------------------------------------------------------------------------------- one-shot E1
ONESHOT_OUTCOMES: tuple[str, ...] = ("tp", "premature", "late", "fp", "tn")


def oneshot_outcome(fired: np.ndarray, t_star: int | None, delta: int = DELTA) -> str:
    """One episode's one-shot outcome (one of ``ONESHOT_OUTCOMES``) from its Complete(t) array."""
    fired = np.asarray(fired, dtype=bool)
    if fired.ndim != 1 or fired.size == 0:
        raise ValueError(f"expected a non-empty 1-D trigger array, got shape {fired.shape}")
    first = int(np.argmax(fired)) if fired.any() else None
    if t_star is None:
        return "tn" if first is None else "fp"
    lo, hi = window_bounds(int(t_star), fired.size, delta)
    if first is None or first > hi:
        return "late"
    return "premature" if first < lo else "tp"


@dataclass(frozen=True)
class OneShotIndicators:
    """Per-episode one-shot outcomes of one method on one bank (episode order shared by all methods)."""

    outcome: np.ndarray  # (N,) str, one of ONESHOT_OUTCOMES
    tasks: np.ndarray    # (N,) str, "group:target"

    def __post_init__(self) -> None:
        outcome = np.asarray(self.outcome, dtype=object)
        if outcome.shape != (len(self.tasks),):
            raise ValueError(f"OneShotIndicators.outcome has shape {outcome.shape}, expected ({len(self.tasks)},)")
        bad = sorted(set(outcome.tolist()) - set(ONESHOT_OUTCOMES))
        if bad:
            raise ValueError(f"OneShotIndicators: unknown outcome(s) {bad}; expected {ONESHOT_OUTCOMES}")
        object.__setattr__(self, "outcome", outcome)
        object.__setattr__(self, "tasks", np.asarray(self.tasks, dtype=object))

    def outcome_columns(self) -> np.ndarray:
        """(N, 6) float indicators TP / FN / FP / TN / premature / late (what the bootstrap re-sums)."""
        o = self.outcome
        premature, late = o == "premature", o == "late"
        return np.stack([o == "tp", premature | late, o == "fp", o == "tn", premature, late],
                        axis=1).astype(np.float64)


def oneshot_indicators(fired: Sequence[np.ndarray], t_stars: Sequence[int | None], tasks: Sequence[str],
                       delta: int = DELTA) -> OneShotIndicators:
    """OneShotIndicators of a bank from each episode's Complete(t) array."""
    if not len(fired) == len(t_stars) == len(tasks):
        raise ValueError(f"{len(fired)} trigger arrays, {len(t_stars)} t* and {len(tasks)} tasks: lengths differ")
    outcome = np.array([oneshot_outcome(f, t, delta) for f, t in zip(fired, t_stars)], dtype=object)
    return OneShotIndicators(outcome.reshape(len(fired)), np.asarray(tasks, dtype=object))


def oneshot_summary(ind: OneShotIndicators) -> dict:
    """Counts (tp, fn, fp, tn, premature, late) and precision / recall / F1 of the first triggers."""
    tp, fn, fp, tn, premature, late = ind.outcome_columns().sum(axis=0)
    rates = e1_from_counts(tp, fn, fp, tn)
    return {"tp": int(tp), "fn": int(fn), "fp": int(fp), "tn": int(tn), "premature": int(premature),
            "late": int(late), **{k: float(rates[k]) for k in ("precision", "recall", "f1")}}


def always_fire_f1(n_events: int, n_episodes: int) -> float:
    """The paper's F1 of a rule that fires at every step: 2E / (2E + N), N the episodes without an event."""
    n_none = n_episodes - n_events
    return float(e1_from_counts(n_events, 0, n_none, 0)["f1"])


def fc_to_beat_always_fire(recall: float, n_events: int, n_episodes: int) -> float | None:
    """The False Completion below which a rule with this recall has a higher E1 F1 than always-fire on this bank.

    Why: F1 = 2TP / (2TP + FP + FN) mixes the two kinds of episode, so whether a detector beats the constant control
    is not visible from its F1 alone. With p = E / n_episodes, recall r and False Completion f, 2TP + FP + FN is
    N_all (2pr + (1 - p) f + p (1 - r)), and F1 > 2p / (1 + p) exactly when r - p > (1 - p) f: each point of recall
    lost must be paid for by 1 / (1 - p) points of False Completion. None for a bank without a no-event episode."""
    if n_events >= n_episodes:
        return None
    p = n_events / n_episodes
    return (recall - p) / (1.0 - p)


# ----------------------------------------------------------------------------------------- E2
@dataclass(frozen=True)
class E2Indicators:
    """Per-episode E2 indicators of one (export, switching) run; each is a numerator / denominator pair."""

    strata: np.ndarray   # (N,) task tuple as "a>b" string: the bootstrap's resampling unit
    columns: np.ndarray  # (N, 2 * len(E2_METRICS)) float: numerator, denominator per metric

    def counts(self) -> np.ndarray:
        return self.columns.sum(axis=0)


def e2_episode_columns(record: Mapping, delta: int = DELTA, source: str = "episode") -> list[float]:
    """Numerator / denominator indicators of every E2 metric for one episode record."""
    for field in ("tasks", "first_success", "switch_step", "success"):
        if field not in record:
            raise ValueError(f"{source}: missing field {field!r} (expected tasks, first_success, switch_step, success)")
    tasks, first = list(record["tasks"]), list(record["first_success"])
    if not tasks or len(first) != len(tasks):
        raise ValueError(f"{source}: first_success has {len(first)} entries for {len(tasks)} tasks")
    if len(tasks) > 1 and "t_star" not in record:
        raise ValueError(f"{source}: missing field 't_star' (a composite's offline first-success step of sub-task 1, "
                         "null if it never succeeded with switching OFF)")
    success, t_hat = bool(record["success"]), record["switch_step"]
    composite = len(tasks) > 1
    single = [float(success), 1.0] if not composite else [0.0, 0.0]
    comp = [float(success), 1.0] if composite else [0.0, 0.0]
    sr21 = [0.0, 0.0]
    timing = {"premature": 0.0, "overrun": 0.0, "hit": 0.0}
    timed = 0.0
    if composite:
        if first[0] is not None:
            sr21 = [float(first[1] is not None), 1.0]
        if record["t_star"] is not None:
            t_star, timed = int(record["t_star"]), 1.0
            if t_hat is None or int(t_hat) > t_star + delta:
                timing["overrun"] = 1.0
            elif int(t_hat) < t_star - delta:
                timing["premature"] = 1.0
            else:
                timing["hit"] = 1.0
    return single + comp + sr21 + [timing["premature"], timed, timing["overrun"], timed, timing["hit"], timed]


def e2_indicators(records: Sequence[Mapping], delta: int = DELTA) -> E2Indicators:
    """E2Indicators of a list of episode records (one run)."""
    cols = np.array([e2_episode_columns(r, delta, f"episode {i}") for i, r in enumerate(records)],
                    dtype=np.float64).reshape(len(records), 2 * len(E2_METRICS))
    strata = np.array([">".join(r["tasks"]) for r in records], dtype=object)
    return E2Indicators(strata, cols)


def e2_from_counts(counts: np.ndarray) -> dict[str, np.ndarray]:
    """E2 rates from summed columns of shape (..., 2 * len(E2_METRICS)); NaN where empty."""
    counts = np.asarray(counts, dtype=np.float64)
    return {m: _ratio(counts[..., 2 * i], counts[..., 2 * i + 1], np.nan) for i, m in enumerate(E2_METRICS)}
