"""The paper's hierarchical bootstrap (appendix "Uncertainty estimation"), vectorised in numpy.

Each replicate resamples episodes *within each task* with replacement, keeping every task's
episode count fixed, and recomputes every reported metric. With the calibration frozen, an
episode's indicators never change, so a replicate is fully described by how many times it draws
each episode: a (B, N) matrix of multiplicities (the task's n_k indices drawn with replacement,
then counted per episode). Every metric's numerator and denominator of every replicate is then one matrix product
with the per-episode indicator columns (counts are small integers, exact in float32).

All methods are summed with the *same* multiplicity matrix, so method differences (A - B) are
paired: their CIs come from the per-replicate differences.

Choices where the paper is silent (written down here):
- 95% intervals are the 2.5 / 97.5 percentiles (numpy's default linear interpolation); the
  point estimate is the metric of the original bank, shown as x +- (hi - lo) / 2.
- Replicates where a metric is undefined (NaN, e.g. False Completion with no no-event episode
  drawn) are left out of its percentiles; a metric undefined in every replicate has CI [NaN, NaN].
- Group F1 and R_worst are recomputed per replicate; groups are fixed (per-task counts are
  fixed, so a group present in the bank is present in every replicate).
- The one-shot F1 and the threshold-free step AUROC / AP (``step_ranking``) are re-summed under the
  same multiplicity matrix (a step weighs what its episode does), so their CIs and differences are
  paired with the paper's metrics'. Adding them draws nothing extra: the paper's CIs are unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from prismatic_cab.eval.core.metrics import (
    E1_METRICS,
    E1Indicators,
    OneShotIndicators,
    e1_from_counts,
    nan_to_none,
    present_groups,
    worst_case_regret,
)
from prismatic_cab.eval.core.step_ranking import PooledSteps

DEFAULT_REPLICATES = 2000
CI_PERCENTILES = (2.5, 97.5)


def replicate_weights(strata: Sequence, n_boot: int = DEFAULT_REPLICATES, seed: int = 0) -> np.ndarray:
    """(n_boot, N) float32 multiplicities: each replicate redraws every stratum's episodes with replacement."""
    strata = np.asarray(strata, dtype=object)
    if strata.ndim != 1 or strata.size == 0:
        raise ValueError(f"strata must be a non-empty 1-D sequence of labels, got shape {strata.shape}")
    if int(n_boot) != n_boot or n_boot < 1:
        raise ValueError(f"number of bootstrap replicates must be an integer >= 1, got {n_boot!r}")
    rng = np.random.default_rng(seed)
    labels, inverse = np.unique(strata.astype(str), return_inverse=True)
    weights = np.empty((int(n_boot), strata.size), dtype=np.float32)
    for k in range(labels.size):
        members = np.flatnonzero(inverse == k)
        n = members.size
        draws = rng.integers(0, n, size=(int(n_boot), n)) + n * np.arange(int(n_boot))[:, None]
        weights[:, members] = np.bincount(draws.ravel(), minlength=int(n_boot) * n).reshape(int(n_boot), n)
    return weights


def weighted_sums(weights: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """(R, K) sums of per-episode indicator columns (N, K) under each row of multiplicities (R, N).

    Small products go through ``np.einsum`` (a plain C loop) rather than a threaded BLAS call: on
    shared CPUs a threaded GEMM of a tiny matrix waits ~10 ms for its threads. Both are exact here.
    """
    weights = np.asarray(weights, dtype=np.float32)
    columns = np.asarray(columns, dtype=np.float32)
    if weights.size * columns.shape[1] < 1 << 24:
        return np.einsum("rn,nk->rk", weights, columns).astype(np.float64)
    return (weights @ columns).astype(np.float64)


def percentile_ci(samples: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """2.5 / 97.5 percentiles along ``axis``, ignoring NaN replicates."""
    samples = np.asarray(samples, dtype=np.float64)
    if not np.isnan(samples).any():
        lo, hi = np.percentile(samples, CI_PERCENTILES, axis=axis)
        return lo, hi
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices -> NaN, by design
        lo, hi = np.nanpercentile(samples, CI_PERCENTILES, axis=axis)
    return lo, hi


def ci_pair(lo, hi) -> list[float | None]:
    return [nan_to_none(lo), nan_to_none(hi)]


def format_pm(x, ci: Sequence | None = None, percent: bool = True, digits: int = 1) -> str:
    """``x ± half-width`` (percent by default), ``n/a`` for undefined values."""
    if x is None or np.isnan(float(x)):
        return "n/a"
    scale = 100.0 if percent else 1.0
    text = f"{float(x) * scale:.{digits}f}"
    if ci is not None and all(c is not None and not np.isnan(float(c)) for c in ci):
        text += f" ± {(float(ci[1]) - float(ci[0])) / 2.0 * scale:.{digits}f}"
    return text


def _check_aligned(indicators: Mapping[str, E1Indicators]) -> np.ndarray:
    if not indicators:
        raise ValueError("bootstrap_e1 needs at least one method")
    methods = list(indicators)
    tasks = indicators[methods[0]].tasks
    for m in methods[1:]:
        other = indicators[m]
        if other.tasks.shape != tasks.shape or not np.array_equal(other.tasks, tasks) \
                or not np.array_equal(other.has_event, indicators[methods[0]].has_event):
            raise ValueError(f"methods {methods[0]!r} and {m!r} are not on the same bank in the same episode "
                             f"order (tasks / t* differ); paired bootstrap needs one shared bank")
    return tasks


def e1_metric_arrays(indicators: Mapping[str, E1Indicators], weights: np.ndarray) -> dict[str, np.ndarray]:
    """Every E1 metric of every method under each row of ``weights`` (R, N).

    Returns arrays of shape (R, M) for counts-based metrics and R_worst, and (R, M, G) for
    ``group_f1`` (groups in ``present_groups`` order, key ``groups`` holds their names).
    """
    tasks = _check_aligned(indicators)
    first = next(iter(indicators.values()))
    groups = first.groups
    names = present_groups(groups)
    onehot = np.stack([np.ones(tasks.size, dtype=bool)] + [groups == g for g in names], axis=1)  # (N, 1+G)
    columns = np.concatenate([(ind.outcome_columns()[:, None, :] * onehot[:, :, None]).reshape(tasks.size, -1)
                              for ind in indicators.values()], axis=1).astype(np.float32)
    sums = weighted_sums(weights, columns)
    sums = sums.reshape(sums.shape[0], len(indicators), 1 + len(names), 4)  # (R, M, 1+G, TP/FN/FP/TN)
    rates = e1_from_counts(*(sums[..., i] for i in range(4)))
    out = {k: rates[k][:, :, 0] for k in E1_METRICS}
    out["group_f1"] = rates["f1"][:, :, 1:]
    out["r_worst"] = worst_case_regret(np.moveaxis(out["group_f1"], 0, -1)).T  # (R, M)
    out["groups"] = np.array(names, dtype=object)
    return out


def oneshot_f1_arrays(oneshot: Mapping[str, OneShotIndicators], weights: np.ndarray) -> np.ndarray:
    """(R, M) one-shot F1 of every method under each row of ``weights`` (R, N)."""
    columns = np.concatenate([ind.outcome_columns()[:, :4] for ind in oneshot.values()], axis=1)
    sums = weighted_sums(weights, columns).reshape(weights.shape[0], len(oneshot), 4)
    return e1_from_counts(*(sums[..., i] for i in range(4)))["f1"]


def step_metric_arrays(steps: Mapping[str, PooledSteps], weights: np.ndarray) -> dict[str, np.ndarray]:
    """(R, M) step AUROC and AP of every method under each row of ``weights`` (R, N)."""
    per = [pooled.metrics(weights) for pooled in steps.values()]
    return {"step_auroc": np.stack([m["auroc"] for m in per], axis=1), "step_ap": np.stack([m["ap"] for m in per],
                                                                                          axis=1)}


def extra_metric_arrays(methods: Sequence[str], weights: np.ndarray, oneshot: Mapping | None,
                        steps: Mapping | None) -> dict[str, np.ndarray]:
    """The metrics beside the paper's (one-shot F1, step AUROC / AP), each (R, M), for the methods given."""
    out = {}
    for name, given in (("oneshot", oneshot), ("steps", steps)):
        if given is not None and list(given) != list(methods):
            raise ValueError(f"bootstrap_e1: {name} is given for {list(given)}, expected the methods {list(methods)}")
    if oneshot is not None:
        out["oneshot_f1"] = oneshot_f1_arrays(oneshot, weights)
    if steps is not None:
        out.update(step_metric_arrays(steps, weights))
    return out


def bootstrap_e1(indicators: Mapping[str, E1Indicators], n_boot: int = DEFAULT_REPLICATES, seed: int = 0,
                 reference: str | None = None, oneshot: Mapping[str, OneShotIndicators] | None = None,
                 steps: Mapping[str, PooledSteps] | None = None) -> dict:
    """Point estimates, 95% CIs and (given ``reference``) paired differences reference - other.

    Returns ``{"methods": {m: {"point": {...}, "ci": {...}}}, "paired": {"ref - m": {...}}}``; every
    metric is a fraction; ``group_f1`` maps group -> value / [lo, hi]; NaN is written as None.
    ``oneshot`` / ``steps`` (same methods, same episode order) add ``oneshot_f1`` / ``step_auroc`` and
    ``step_ap`` to every point, CI and paired difference.
    """
    methods = list(indicators)
    if reference is not None and reference not in indicators:
        raise ValueError(f"reference method {reference!r} is not among the evaluated methods {methods}")
    tasks = _check_aligned(indicators)
    ones, weights = np.ones((1, tasks.size), dtype=np.float32), replicate_weights(tasks, n_boot, seed)
    point = e1_metric_arrays(indicators, ones)
    reps = e1_metric_arrays(indicators, weights)
    point.update(extra_metric_arrays(methods, ones, oneshot, steps))
    reps.update(extra_metric_arrays(methods, weights, oneshot, steps))
    groups = list(point["groups"])
    scalar = (*E1_METRICS, "r_worst", *(k for k in ("oneshot_f1", "step_auroc", "step_ap") if k in point))
    lo, hi = {}, {}
    for k in (*scalar, "group_f1"):
        lo[k], hi[k] = percentile_ci(reps[k])
    result: dict = {"methods": {}, "paired": {}, "n_bootstrap": int(n_boot), "seed": seed, "groups": groups}
    for j, m in enumerate(methods):
        p = {k: nan_to_none(point[k][0, j]) for k in scalar}
        p["group_f1"] = {g: nan_to_none(point["group_f1"][0, j, i]) for i, g in enumerate(groups)}
        c = {k: ci_pair(lo[k][j], hi[k][j]) for k in scalar}
        c["group_f1"] = {g: ci_pair(lo["group_f1"][j, i], hi["group_f1"][j, i]) for i, g in enumerate(groups)}
        result["methods"][m] = {"point": p, "ci": c}
    if reference is not None:
        r = methods.index(reference)
        for j, m in enumerate(methods):
            if j == r:
                continue
            entry = {}
            for k in scalar:
                d_lo, d_hi = percentile_ci(reps[k][:, r] - reps[k][:, j])
                entry[k] = {"diff": nan_to_none(point[k][0, r] - point[k][0, j]), "ci": ci_pair(d_lo, d_hi)}
            entry["group_f1"] = {}
            for i, g in enumerate(groups):
                d_lo, d_hi = percentile_ci(reps["group_f1"][:, r, i] - reps["group_f1"][:, j, i])
                entry["group_f1"][g] = {"diff": nan_to_none(point["group_f1"][0, r, i] - point["group_f1"][0, j, i]),
                                        "ci": ci_pair(d_lo, d_hi)}
            result["paired"][f"{reference} - {m}"] = entry
    return result
