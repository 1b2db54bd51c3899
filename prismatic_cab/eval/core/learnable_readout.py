"""The dev-only learnable readout (paper, appendix "Readout-kernel Analysis"): s_t = sigmoid(MLP(p_t)).

Why in numpy: the ablation asks whether a higher-capacity readout of the *same* BPT posterior
beats the fixed kernel under the same dev-only calibration. A 20 -> hidden -> 1 MLP trained
full-batch needs no torch, stays deterministic, and its weights are small enough to live in
``calibration.json`` beside the rule, frozen for test.

Model: s = sigmoid(w2 . relu(W1 p + b1) + b2). Labels: 1 for steps inside the E1 tolerance
window |t - t*| <= Delta, 0 elsewhere and on every step of no-event episodes. Loss: class-balanced
binary cross-entropy (each class carries half the total weight). Optimiser: full-batch Adam.

Choices where the paper is silent (written down here):
- He-normal init of W1 and w2 (zero biases) from ``numpy.random.default_rng(seed)``; Adam with
  lr 1e-2, betas (0.9, 0.999), eps 1e-8, ``steps`` = 300 full-batch steps, no weight decay.
- At most ``max_frames`` (default 50,000) dev frames are used: above that, a seeded uniform
  subsample of frames (the class weights are computed on the subsample). This keeps a large dev
  bank (thousands of 600-step episodes) to about ten seconds on a CPU (~2 ms per step per 4k frames).
- Probabilities below 1e-30 are read as 0 (in ``fit`` and ``__call__`` alike): subnormal floats
  make numpy arithmetic ~10x slower and carry no information about the boundary.
- ``fit`` sees only the arrays it is given; the caller passes the dev bank's posteriors. The
  fitted readout records the number of episodes / frames and a SHA-256 fingerprint of its
  training data (``trained_on``) so a run can prove which bank it was fit on.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prismatic_cab.eval.core.metrics import DELTA

READOUT_KIND = "mlp1"
TINY = 1e-30


def window_labels(length: int, t_star: int | None, delta: int = DELTA) -> np.ndarray:
    """(T,) 0/1 labels: 1 inside |t - t*| <= delta, all 0 for a no-event episode."""
    y = np.zeros(length, dtype=np.float64)
    if t_star is not None:
        if not 0 <= t_star < length:
            raise ValueError(f"t* = {t_star} outside the episode's steps [0, {length})")
        y[max(0, t_star - delta):t_star + delta + 1] = 1.0
    return y


def fingerprint(posteriors: Sequence[np.ndarray], t_stars: Sequence[int | None]) -> str:
    """SHA-256 over the training arrays and t* values (identifies the bank a readout was fit on)."""
    h = hashlib.sha256()
    for p, t in zip(posteriors, t_stars):
        h.update(np.ascontiguousarray(p, dtype=np.float64).tobytes())
        h.update(str(t).encode())
    return h.hexdigest()


def _flush_tiny(p: np.ndarray) -> np.ndarray:
    return np.where(np.abs(p) < TINY, 0.0, p)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))  # numerically stable logistic


@dataclass(frozen=True)
class LearnableReadout:
    """A fitted, frozen MLP readout of a BPT posterior."""

    W1: np.ndarray  # (hidden, V)
    b1: np.ndarray  # (hidden,)
    w2: np.ndarray  # (hidden,)
    b2: float
    delta: int = DELTA
    trained_on: dict | None = None

    @property
    def input_size(self) -> int:
        return int(self.W1.shape[1])

    def __call__(self, posterior: np.ndarray) -> np.ndarray:
        """Scores in [0, 1] for posteriors of shape (..., V): (T, V) -> (T,), (V,) -> ()."""
        p = _flush_tiny(np.asarray(posterior, dtype=np.float64))
        if p.shape[-1:] != (self.input_size,):
            raise ValueError(f"posterior last axis {p.shape[-1:]} != readout input size {self.input_size} "
                             f"(the BPT vocabulary it was fit on)")
        h = np.maximum(0.0, p @ self.W1.T + self.b1)
        return _sigmoid(h @ self.w2 + self.b2)

    def to_json(self) -> dict:
        return {"kind": READOUT_KIND, "input_size": self.input_size, "hidden": int(self.W1.shape[0]),
                "delta": self.delta, "W1": self.W1.tolist(), "b1": self.b1.tolist(), "w2": self.w2.tolist(),
                "b2": float(self.b2), "trained_on": self.trained_on}

    @classmethod
    def from_json(cls, d: object, source: str = "learnable readout") -> LearnableReadout:
        if not isinstance(d, dict) or d.get("kind") != READOUT_KIND:
            raise ValueError(f"{source}: expected an object with kind {READOUT_KIND!r}")
        try:
            W1 = np.asarray(d["W1"], dtype=np.float64)
            b1 = np.asarray(d["b1"], dtype=np.float64)
            w2 = np.asarray(d["w2"], dtype=np.float64)
            b2 = float(d["b2"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{source}: bad or missing weights ({e!r}); expected W1, b1, w2, b2") from None
        hidden, size = d.get("hidden"), d.get("input_size")
        if W1.shape != (hidden, size) or b1.shape != (hidden,) or w2.shape != (hidden,):
            raise ValueError(f"{source}: weight shapes W1 {W1.shape}, b1 {b1.shape}, w2 {w2.shape} do not match "
                             f"hidden = {hidden}, input_size = {size}")
        if not all(np.isfinite(a).all() for a in (W1, b1, w2)) or not np.isfinite(b2):
            raise ValueError(f"{source}: weights must be finite")
        return cls(W1, b1, w2, b2, int(d.get("delta", DELTA)), d.get("trained_on"))


def fit(posteriors: Sequence[np.ndarray], t_stars: Sequence[int | None], delta: int = DELTA, hidden: int = 32,
        steps: int = 300, seed: int = 0, lr: float = 1e-2, max_frames: int = 50_000) -> LearnableReadout:
    """Fit the readout on dev posteriors (each (T_i, V)) with window labels; deterministic given ``seed``."""
    if len(posteriors) != len(t_stars) or not posteriors:
        raise ValueError(f"need one t* per posterior and at least one episode, got {len(posteriors)} posteriors "
                         f"and {len(t_stars)} t*")
    arrays = [np.asarray(p, dtype=np.float64) for p in posteriors]
    size = arrays[0].shape[-1]
    for i, p in enumerate(arrays):
        if p.ndim != 2 or p.shape[1] != size or p.shape[0] == 0:
            raise ValueError(f"posterior {i} has shape {p.shape}; expected (T_i, {size}) like the first one")
        if not np.isfinite(p).all():
            raise ValueError(f"posterior {i} is not finite")
    X = _flush_tiny(np.concatenate(arrays))
    y = np.concatenate([window_labels(len(p), t, delta) for p, t in zip(arrays, t_stars)])
    rng = np.random.default_rng(seed)
    if X.shape[0] > max_frames:
        keep = np.sort(rng.choice(X.shape[0], size=max_frames, replace=False))
        X, y = X[keep], y[keep]
    n_pos = y.sum()
    if n_pos == 0 or n_pos == y.size:
        raise ValueError("the learnable readout needs dev frames both inside and outside the +-Delta window "
                         f"(got {int(n_pos)} positives of {y.size})")
    sample_w = np.where(y > 0, 0.5 / n_pos, 0.5 / (y.size - n_pos))  # sums to 1, half per class
    params = {"W1": rng.normal(0.0, np.sqrt(2.0 / size), (hidden, size)), "b1": np.zeros(hidden),
              "w2": rng.normal(0.0, np.sqrt(2.0 / hidden), hidden), "b2": np.zeros(())}
    m = {k: np.zeros_like(v) for k, v in params.items()}
    v = {k: np.zeros_like(x) for k, x in params.items()}
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    for step in range(1, int(steps) + 1):
        pre = X @ params["W1"].T + params["b1"]
        h = np.maximum(0.0, pre)
        prob = _sigmoid(h @ params["w2"] + params["b2"])
        g_logit = sample_w * (prob - y)                    # d(weighted BCE)/d(logit)
        g_h = np.outer(g_logit, params["w2"]) * (pre > 0)
        grads = {"W1": g_h.T @ X, "b1": g_h.sum(0), "w2": h.T @ g_logit, "b2": np.asarray(g_logit.sum())}
        for k, g in grads.items():
            m[k] = beta1 * m[k] + (1 - beta1) * g
            v[k] = beta2 * v[k] + (1 - beta2) * g * g
            m_hat = m[k] / (1 - beta1 ** step)
            v_hat = v[k] / (1 - beta2 ** step)
            params[k] = params[k] - lr * m_hat / (np.sqrt(v_hat) + eps)
    trained_on = {"n_episodes": len(arrays), "n_frames": int(X.shape[0]),
                  "fingerprint": fingerprint(arrays, t_stars), "seed": seed, "steps": int(steps)}
    return LearnableReadout(params["W1"], params["b1"], params["w2"], float(params["b2"]), delta, trained_on)


def training_loss(readout: LearnableReadout, posteriors: Sequence[np.ndarray], t_stars: Sequence[int | None]) -> float:
    """Class-balanced BCE of a readout on a bank (diagnostics and tests)."""
    X = np.concatenate([np.asarray(p, dtype=np.float64) for p in posteriors])
    y = np.concatenate([window_labels(len(p), t, readout.delta) for p, t in zip(posteriors, t_stars)])
    prob = np.clip(readout(X), 1e-12, 1 - 1e-12)
    n_pos = max(y.sum(), 1.0)
    w = np.where(y > 0, 0.5 / n_pos, 0.5 / max(y.size - y.sum(), 1.0))
    return float(-(w * (y * np.log(prob) + (1 - y) * np.log(1 - prob))).sum())
