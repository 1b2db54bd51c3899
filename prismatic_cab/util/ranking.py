"""AUROC and average precision of a ranking from cumulative counts at its distinct score values (numpy only).

Why one low-level module: the trainer's held-out curves (``training/dev_pass.py``) and the evaluation's
step metrics (``eval/core/step_ranking.py``) must report the same AUROC for the same scores, and training
may not import evaluation. Inputs are the cumulative positive / negative weights at the end of each run
of tied scores, in decreasing score order, for R weightings at once: shape (R, G).
- AUROC = P(s_pos > s_neg) + 1/2 P(s_pos = s_neg) (Mann-Whitney; ties count half).
- AP = sum_k (R_k - R_{k-1}) P_k over the distinct values, all ties entering together, R_0 = 0:
  what ``sklearn.metrics.average_precision_score`` computes.
Both are NaN where undefined (AUROC without a positive or a negative; AP without a positive).
"""

from __future__ import annotations

import numpy as np


def tied_group_ends(sorted_desc: np.ndarray) -> np.ndarray:
    """Index one past the last element of each run of equal values of a decreasingly sorted array."""
    sorted_desc = np.asarray(sorted_desc)
    return np.append(np.flatnonzero(np.diff(sorted_desc) != 0) + 1, sorted_desc.size)


def auroc_from_counts(tps: np.ndarray, fps: np.ndarray) -> np.ndarray:
    """(R,) AUROC from cumulative positive / negative weights (R, G) at the tied groups' ends."""
    p, n = tps[:, -1], fps[:, -1]
    d_tp = np.diff(tps, axis=1, prepend=0.0)
    d_fp = np.diff(fps, axis=1, prepend=0.0)
    below = n[:, None] - fps                 # negatives strictly below each group
    wins = (d_tp * below + 0.5 * d_tp * d_fp).sum(axis=1)
    den = p * n
    out = np.full(p.shape, np.nan)
    np.divide(wins, den, out=out, where=den > 0)
    return out


def average_precision_from_counts(tps: np.ndarray, fps: np.ndarray) -> np.ndarray:
    """(R,) average precision from cumulative positive / negative weights (R, G) at the tied groups' ends."""
    p = tps[:, -1]
    d_tp = np.diff(tps, axis=1, prepend=0.0)
    total = tps + fps
    precision = np.divide(tps, total, out=np.zeros_like(tps), where=total > 0)
    out = np.full(p.shape, np.nan)
    np.divide((d_tp * precision).sum(axis=1), p, out=out, where=p > 0)
    return out


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """AUROC of one set of scores against 0/1 labels (ties one half); NaN without both classes."""
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = np.asarray(labels, dtype=bool).reshape(-1)
    if scores.shape != labels.shape:
        raise ValueError(f"{scores.size} scores but {labels.size} labels")
    if not np.isfinite(scores).all():
        raise ValueError("auroc: scores must be finite")
    order = np.argsort(-scores, kind="stable")
    ends = tied_group_ends(scores[order]) - 1
    pos = labels[order].astype(np.float64)
    tps, fps = np.cumsum(pos)[ends], np.cumsum(1.0 - pos)[ends]
    return float(auroc_from_counts(tps[None], fps[None])[0])
