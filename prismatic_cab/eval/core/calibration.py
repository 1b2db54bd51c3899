"""Dev-only calibration of one global switching rule (theta, L) per method, and the frozen ``calibration.json``.

Why an exact search: with switching OFF an episode's E1 outcome depends on theta only through
two numbers, the maximum of S_t over the whole episode (has_any_trigger iff max >= theta) and,
for event episodes, the maximum inside the +-Delta window (hit_in_window iff max >= theta). The
dev F1 is therefore a step function of theta that only changes at those per-episode maxima, so
every maximum is a candidate and nothing between them can do better. TP(theta) and FP(theta) for
all candidates come from two sorted arrays and ``searchsorted`` (O(N log N) per L).

Selection (paper appendix "Calibration protocol" + issue section 3): maximise dev Completion-F1;
ties -> lower dev False Completion -> smaller L -> larger theta. Deterministic: F1 is compared as
the float 2TP / (2TP + FP + FN), which is bit-identical for equal ratios of integers.

``criterion="oneshot_f1"`` (an option; the paper's ``"f1"`` is the default) maximises the dev F1 of
the *first* trigger instead (``metrics.oneshot_outcome``), with the same tie-breaks. It is exact by
the same argument: an event episode's first trigger lies in the window iff a < theta <= b, with a
the maximum of S_t before the window (-inf if the window starts at step 0) and b the maximum up to
the window's end; it is premature iff theta <= a and late iff theta > b; a no-event episode fires
iff theta <= its maximum. Candidates are every distinct value of S_t of the dev streams for each L.

Choices where the paper is silent (written down here):
- theta candidates are only the per-episode maxima (all inside the dev min-max range of S_t, as
  the paper asks); "never trigger" is not a candidate, so a bank without events still yields a
  rule (F1 = 0, the largest maximum: fewest false completions).
- False Completion of a dev bank without no-event episodes is undefined; for the tie-break it
  counts as 0 for every candidate (FP = 0 there anyway), so the next keys decide.
- Every L of the grid must satisfy 1 <= L <= 2 * Delta (the paper's "up to about 2 Delta").
- ``calibration.json`` also keeps, per method, the best (theta, F1, False Completion) of every L
  of the grid (``grid``), so the choice can be audited without the dev bank.

The frozen file these rules are written to and read from is ``calibration_file.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prismatic_cab.eval.core.metrics import DELTA, e1_from_counts, indicators_from_triggers, nan_to_none, window_bounds
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers

DEFAULT_L_GRID: tuple[int, ...] = (1, 2, 4, 8, 12, 16, 24, 32, 40)
#: dev metric a rule is chosen by: the paper's Completion-F1, or the F1 of the first trigger (one-shot)
CRITERIA: tuple[str, ...] = ("f1", "oneshot_f1")


def validate_L_grid(L_grid: Sequence[int], delta: int = DELTA) -> tuple[int, ...]:
    grid = tuple(L_grid)
    if not grid:
        raise ValueError("the L grid is empty; give at least one window length")
    for L in grid:
        if isinstance(L, bool) or not isinstance(L, (int, np.integer)) or not 1 <= L <= 2 * delta:
            raise ValueError(f"L grid value {L!r} must be an integer in [1, 2*Delta = {2 * delta}]")
    if len(set(grid)) != len(grid):
        raise ValueError(f"L grid {list(grid)} has duplicates")
    return tuple(sorted(int(L) for L in grid))


def episode_maxima(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], L: int,
                   delta: int = DELTA) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: max S_t over the episode, and max S_t inside the window (-inf for no-event)."""
    if len(scores) != len(t_stars):
        raise ValueError(f"{len(scores)} score streams but {len(t_stars)} t* values")
    whole = np.empty(len(scores))
    window = np.full(len(scores), -np.inf)
    for i, (s, t_star) in enumerate(zip(scores, t_stars)):
        S = aggregate(s, L)
        if S.size == 0:
            raise ValueError(f"episode {i} has an empty score stream")
        whole[i] = S.max()
        if t_star is not None:
            lo, hi = window_bounds(int(t_star), S.size, delta)
            window[i] = S[lo:hi + 1].max()
    return whole, window


def _count_at_least(sorted_values: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    return sorted_values.size - np.searchsorted(sorted_values, thresholds, side="left")


def selection_order(f1: np.ndarray, false_completion: np.ndarray, L: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Candidate indices, best first: higher F1, then lower False Completion, smaller L, larger theta."""
    fc_key = np.nan_to_num(np.asarray(false_completion, dtype=np.float64), nan=0.0)
    return np.lexsort((-np.asarray(theta, dtype=np.float64), np.asarray(L), fc_key,
                       -np.asarray(f1, dtype=np.float64)))  # np.lexsort: the last key is the primary one


@dataclass(frozen=True)
class Calibration:
    """The chosen rule, the dev metrics that chose it and the best candidate of every L."""

    rule: SwitchRule
    dev: dict
    grid: list[dict]


def check_criterion(criterion: str) -> str:
    if criterion not in CRITERIA:
        raise ValueError(f"calibrate_by: expected one of {list(CRITERIA)}, got {criterion!r}")
    return criterion


def oneshot_bounds(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], L: int,
                   delta: int = DELTA) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per episode (a, b, whole) of the one-shot search (module docstring), and every S_t value."""
    a = np.full(len(scores), -np.inf)
    b = np.full(len(scores), -np.inf)
    whole = np.empty(len(scores))
    values = []
    for i, (s, t_star) in enumerate(zip(scores, t_stars)):
        S = aggregate(s, L)
        if S.size == 0:
            raise ValueError(f"episode {i} has an empty score stream")
        whole[i] = S.max()
        values.append(S)
        if t_star is not None:
            lo, hi = window_bounds(int(t_star), S.size, delta)
            a[i] = S[:lo].max() if lo > 0 else -np.inf
            b[i] = S[:hi + 1].max()
    return a, b, whole, np.unique(np.concatenate(values))


def _oneshot_candidates(scores, t_stars, grid, delta, has_event) -> dict[str, np.ndarray]:
    cand = {k: [] for k in ("L", "theta", "tp", "fp")}
    for L in grid:
        a, b, whole, thetas = oneshot_bounds(scores, t_stars, L, delta)
        tp = _count_at_least(np.sort(b[has_event]), thetas) - _count_at_least(np.sort(a[has_event]), thetas)
        cand["L"].append(np.full(thetas.size, L))
        cand["theta"].append(thetas)
        cand["tp"].append(tp)
        cand["fp"].append(_count_at_least(np.sort(whole[~has_event]), thetas))
    return {k: np.concatenate(v) for k, v in cand.items()}


def calibrate(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], kernel: str, *,
              L_grid: Sequence[int] = DEFAULT_L_GRID, delta: int = DELTA, H: int = 0,
              criterion: str = "f1") -> Calibration:
    """Exact dev search of (theta, L) for one method's score streams (switching OFF), by ``criterion``."""
    grid = validate_L_grid(L_grid, delta)
    if not len(scores):
        raise ValueError("calibration needs at least one dev episode")
    if check_criterion(criterion) == "oneshot_f1":
        return _calibrate_oneshot(scores, t_stars, kernel, grid, delta, H)
    has_event = np.array([t is not None for t in t_stars], dtype=bool)
    n_event, n_none = int(has_event.sum()), int((~has_event).sum())
    cand = {k: [] for k in ("L", "theta", "tp", "fp")}
    for L in grid:
        whole, window = episode_maxima(scores, t_stars, L, delta)
        thetas = np.unique(np.concatenate([whole, window[has_event]]))
        tp = _count_at_least(np.sort(window[has_event]), thetas)
        fp = _count_at_least(np.sort(whole[~has_event]), thetas)
        cand["L"].append(np.full(thetas.size, L))
        cand["theta"].append(thetas)
        cand["tp"].append(tp)
        cand["fp"].append(fp)
    L_arr, theta, tp, fp = (np.concatenate(cand[k]) for k in ("L", "theta", "tp", "fp"))
    fn, tn = n_event - tp, n_none - fp
    rates = e1_from_counts(tp, fn, fp, tn)
    f1 = rates["f1"]
    order = selection_order(f1, rates["false_completion"], L_arr, theta)
    best = int(order[0])
    rule = SwitchRule(kernel=kernel, theta=float(theta[best]), L=int(L_arr[best]), H=H)
    dev = {"tp": int(tp[best]), "fn": int(fn[best]), "fp": int(fp[best]), "tn": int(tn[best]),
           "n_episodes": len(scores), **{k: nan_to_none(v[best]) for k, v in rates.items()}}
    per_L = []
    for L in grid:
        i = next(int(j) for j in order if L_arr[j] == L)
        per_L.append({"L": L, "theta": float(theta[i]), "f1": float(f1[i]),
                      "false_completion": nan_to_none(rates["false_completion"][i])})
    return Calibration(rule=rule, dev=dev, grid=per_L)


def _calibrate_oneshot(scores, t_stars, kernel, grid, delta, H) -> Calibration:
    has_event = np.array([t is not None for t in t_stars], dtype=bool)
    n_event, n_none = int(has_event.sum()), int((~has_event).sum())
    c = _oneshot_candidates(scores, t_stars, grid, delta, has_event)
    rates = e1_from_counts(c["tp"], n_event - c["tp"], c["fp"], n_none - c["fp"])
    order = selection_order(rates["f1"], rates["false_completion"], c["L"], c["theta"])
    best = int(order[0])
    rule = SwitchRule(kernel=kernel, theta=float(c["theta"][best]), L=int(c["L"][best]), H=H)
    per_L = []
    for L in grid:
        i = next(int(j) for j in order if c["L"][j] == L)
        per_L.append({"L": L, "theta": float(c["theta"][i]), "oneshot_f1": float(rates["f1"][i]),
                      "false_completion": nan_to_none(rates["false_completion"][i])})
    return Calibration(rule=rule, dev=rule_dev_metrics(scores, t_stars, rule, delta), grid=per_L)


def rule_dev_metrics(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], rule: SwitchRule,
                     delta: int = DELTA) -> dict:
    """The paper's dev counts and rates of a chosen rule, replayed on the dev streams."""
    fired = [triggers(s, rule) for s in scores]
    ind = indicators_from_triggers(fired, t_stars, ["dev:episode"] * len(scores), delta)
    tp, fn, fp, tn = (int(x) for x in ind.outcome_columns().sum(axis=0))
    rates = e1_from_counts(tp, fn, fp, tn)
    return {"tp": tp, "fn": fn, "fp": fp, "tn": tn, "n_episodes": len(scores),
            **{k: nan_to_none(v) for k, v in rates.items()}}


# ------------------------------------------------------------------------------ calibration.json
