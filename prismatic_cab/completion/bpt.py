"""``BPTVocab``: the event-local Boundary-Phase Token vocabulary (paper, Appendix "Training specification").

For a signed distance d = t - t* to the first-success event and window radius K:
Hit if |d| <= 1; Before[b] / After[b] with b = floor(|d| / 2) if 2 <= |d| <= K-1; out-of-window
(OW) if |d| >= K. So |Y| = 2*floor((K-1)/2) + 2 (20 for K=20). Class ids are ordered by signed
distance -- Before[B] .. Before[1], Hit, After[1] .. After[B], then OW -- so a posterior plots as
a left-to-right timeline. Bin centres are -2b, 0, +2b, and |centre(OW)| = K, used only in the
proximity kernels of the readout (paper, Appendix "Readout-kernel Analysis").
"""

from __future__ import annotations

import numpy as np
import torch

READOUT_KERNELS: tuple[str, ...] = ("full", "before", "after", "constant")


class BPTVocab:
    """Binning, names, bin centres and fixed readout kernels for window radius ``K``."""

    def __init__(self, K: int = 20) -> None:
        if int(K) != K or K < 2:
            raise ValueError(f"BPT window radius K must be an integer >= 2, got {K!r}")
        self.K = int(K)
        self.num_side_bins = (self.K - 1) // 2
        self.size = 2 * self.num_side_bins + 2
        self.hit_id = self.num_side_bins
        self.ow_id = self.size - 1

    def __len__(self) -> int:
        return self.size

    def __repr__(self) -> str:
        return f"BPTVocab(K={self.K}, size={self.size})"

    def labels(self, d: np.ndarray) -> np.ndarray:
        """Vectorised class ids for integer signed distances d = t - t* (any shape)."""
        d = np.asarray(d, dtype=np.int64)
        a = np.abs(d)
        b = a // 2
        side = np.where(d < 0, self.hit_id - b, self.hit_id + b)
        return np.where(a <= 1, self.hit_id, np.where(a <= self.K - 1, side, self.ow_id)).astype(np.int64)

    def label(self, d: int) -> int:
        """Class id for one signed distance d = t - t*."""
        return int(self.labels(np.array(d)))

    def name(self, y: int) -> str:
        """``Before[b]``, ``Hit``, ``After[b]`` or ``OW``."""
        y = self._check(y)
        if y == self.ow_id:
            return "OW"
        if y == self.hit_id:
            return "Hit"
        return f"Before[{self.hit_id - y}]" if y < self.hit_id else f"After[{y - self.hit_id}]"

    def center(self, y: int) -> float:
        """Representative signed distance of class y (bin centre; K for OW)."""
        return float(self.centers()[self._check(y)])

    def centers(self) -> np.ndarray:
        """Bin-centre signed distances of all classes, shape (size,)."""
        c = 2.0 * (np.arange(self.size, dtype=np.float64) - self.hit_id)
        c[self.ow_id] = float(self.K)
        return c

    def weights(self, kind: str = "full") -> np.ndarray:
        """Fixed readout kernel w_y over the vocabulary: full / before / after / constant."""
        delta = self.centers()
        tri = np.maximum(0.0, self.K - np.abs(delta))
        is_ow = np.arange(self.size) == self.ow_id
        if kind == "full":
            w = tri
        elif kind == "before":
            w = tri * ((delta <= 0) & ~is_ow)
        elif kind == "after":
            w = tri * ((delta >= 0) & ~is_ow)
        elif kind == "constant":
            w = (~is_ow).astype(np.float64)
        else:
            raise ValueError(f"unknown readout kernel {kind!r}; expected one of {READOUT_KERNELS}")
        return w

    def score(self, posterior, kind: str = "full"):
        """s_t = sum_y w_y p_t(y) over the last axis; accepts numpy arrays or torch tensors."""
        w = self.weights(kind)
        if isinstance(posterior, torch.Tensor):
            if posterior.shape[-1] != self.size:
                raise ValueError(f"posterior last axis {posterior.shape[-1]} != BPT vocabulary size {self.size}")
            return posterior @ torch.as_tensor(w, dtype=posterior.dtype, device=posterior.device)
        posterior = np.asarray(posterior, dtype=np.float64)
        if posterior.shape[-1] != self.size:
            raise ValueError(f"posterior last axis {posterior.shape[-1]} != BPT vocabulary size {self.size}")
        return posterior @ w

    def _check(self, y: int) -> int:
        if not 0 <= int(y) < self.size:
            raise ValueError(f"BPT class id {y} outside [0, {self.size})")
        return int(y)
