"""Threshold-free detection: how well a method's raw per-step score s_t ranks in-window steps above the rest.

Why: the paper's E1 is read through a calibrated (theta, L); on a bank where most episodes hold an
event, "fire at every step" wins it. Step AUROC and average precision (AP) need no threshold, so a
constant score gets AUROC 0.5 and AP = the in-window base rate, and any real ranking shows above
those floors. Labels: 1 at step t of an episode with an event when |t - t*| <= Delta (the E1
window), else 0; every step of every episode is pooled; the score is s_t before the L-sum.

Definitions (``util.ranking``; one code path for the point estimate and every bootstrap replicate,
with step weights = the multiplicity of the step's episode in the replicate, 1 for the point):
AUROC counts ties one half; AP is ``sklearn.metrics.average_precision_score``'s; both NaN (null in
JSON) where undefined.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prismatic_cab.eval.core.metrics import DELTA, window_bounds
from prismatic_cab.util.ranking import auroc_from_counts, average_precision_from_counts, tied_group_ends

#: bootstrap replicates processed at once (bounds the (replicates, steps) work arrays)
REPLICATE_CHUNK = 64


def window_labels(length: int, t_star: int | None, delta: int = DELTA) -> np.ndarray:
    """(length,) bool: the steps with |t - t*| <= delta (none for an episode without an event)."""
    labels = np.zeros(int(length), dtype=bool)
    if t_star is not None:
        lo, hi = window_bounds(int(t_star), int(length), delta)
        labels[lo:hi + 1] = True
    return labels


@dataclass(frozen=True)
class PooledSteps:
    """Every step of a bank, sorted once by decreasing score: what AUROC / AP of any weighting need."""

    episode: np.ndarray     # (S,) episode index of each step, in decreasing-score order
    positive: np.ndarray    # (S,) bool in-window label, same order
    group_end: np.ndarray   # (G,) index one past the last step of each run of tied scores
    n_episodes: int

    @classmethod
    def from_streams(cls, scores: Sequence[np.ndarray], t_stars: Sequence[int | None],
                     delta: int = DELTA) -> PooledSteps:
        if len(scores) != len(t_stars):
            raise ValueError(f"{len(scores)} score streams but {len(t_stars)} t* values")
        if not len(scores):
            raise ValueError("step metrics need at least one episode")
        values, labels, owners = [], [], []
        for i, (s, t_star) in enumerate(zip(scores, t_stars)):
            s = np.asarray(s, dtype=np.float64).reshape(-1)
            if s.size == 0:
                raise ValueError(f"episode {i} has an empty score stream")
            if not np.isfinite(s).all():
                raise ValueError(f"episode {i} has a non-finite score")
            values.append(s)
            labels.append(window_labels(s.size, t_star, delta))
            owners.append(np.full(s.size, i, dtype=np.int64))
        value = np.concatenate(values)
        order = np.argsort(-value, kind="stable")
        return cls(np.concatenate(owners)[order], np.concatenate(labels)[order], tied_group_ends(value[order]),
                   len(scores))

    def metrics(self, episode_weights: np.ndarray) -> dict[str, np.ndarray]:
        """``auroc`` and ``ap`` of shape (R,) for episode weights (R, n_episodes)."""
        weights = np.asarray(episode_weights, dtype=np.float64)
        if weights.ndim != 2 or weights.shape[1] != self.n_episodes:
            raise ValueError(f"episode weights of shape {weights.shape}, expected (R, {self.n_episodes})")
        out = {"auroc": np.empty(weights.shape[0]), "ap": np.empty(weights.shape[0])}
        for lo in range(0, weights.shape[0], REPLICATE_CHUNK):
            w = weights[lo: lo + REPLICATE_CHUNK][:, self.episode]          # (r, S) step weights
            pos = np.where(self.positive, w, 0.0)
            tps = np.cumsum(pos, axis=1)[:, self.group_end - 1]            # (r, G) at each distinct value
            fps = np.cumsum(w - pos, axis=1)[:, self.group_end - 1]
            out["auroc"][lo: lo + REPLICATE_CHUNK] = auroc_from_counts(tps, fps)
            out["ap"][lo: lo + REPLICATE_CHUNK] = average_precision_from_counts(tps, fps)
        return out

    def point(self) -> dict[str, float]:
        """AUROC and AP of the bank itself (every step weight 1)."""
        m = self.metrics(np.ones((1, self.n_episodes)))
        return {"auroc": float(m["auroc"][0]), "ap": float(m["ap"][0])}


def step_metrics(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], delta: int = DELTA) -> dict:
    """``{"auroc", "ap", "base_rate", "n_steps"}`` of one method's raw per-step scores on a bank."""
    pooled = PooledSteps.from_streams(scores, t_stars, delta)
    point = pooled.point()
    return {**point, "base_rate": float(pooled.positive.mean()), "n_steps": int(pooled.positive.size)}
