"""Foveated (mu-law) camera quantisation, as in VPT's ``ActionTransformer`` with JarvisVLA's bins.

Small mouse motions matter for GUI cursor work and large ones for turning, so bins are dense near
zero. With ``binsize=1, maxval=10, mu=20`` each axis has 21 bins and the joint (pitch, yaw) token
has 441 classes; (0, 0) is the centre bin of both axes.
"""

from __future__ import annotations

import numpy as np


class MuLawCameraQuantizer:
    """Maps camera degrees [pitch, yaw] to joint bin ids and back to bin centres."""

    def __init__(self, binsize: float = 1.0, maxval: float = 10.0, mu: float = 20.0) -> None:
        if binsize <= 0 or maxval <= 0 or mu <= 0:
            raise ValueError(f"camera quantiser needs positive binsize/maxval/mu, got {binsize}/{maxval}/{mu}")
        n = 2 * maxval / binsize + 1
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"2*maxval/binsize must be an integer, got maxval={maxval} binsize={binsize}")
        self.binsize, self.maxval, self.mu = float(binsize), float(maxval), float(mu)
        self.bins_per_axis = int(round(n))
        self.num_classes = self.bins_per_axis**2
        self.null_bin = self.bins_per_axis // 2
        self.null_id = self.null_bin * self.bins_per_axis + self.null_bin

    def discretize(self, degrees: np.ndarray) -> np.ndarray:
        """Per-axis bin index for camera motion in degrees (any shape)."""
        x = np.clip(np.asarray(degrees, dtype=np.float64), -self.maxval, self.maxval) / self.maxval
        v = np.sign(x) * np.log1p(self.mu * np.abs(x)) / np.log1p(self.mu) * self.maxval
        return np.round((v + self.maxval) / self.binsize).astype(np.int64)

    def undiscretize(self, bins: np.ndarray) -> np.ndarray:
        """Bin centre in degrees for per-axis bin indices (the inverse mu-law of the bin value)."""
        bins = np.asarray(bins)
        if bins.size and (bins.min() < 0 or bins.max() >= self.bins_per_axis):
            raise ValueError(f"camera bin outside [0, {self.bins_per_axis}): {bins.min()}..{bins.max()}")
        v = (bins.astype(np.float64) * self.binsize - self.maxval) / self.maxval
        return np.sign(v) * (np.power(1.0 + self.mu, np.abs(v)) - 1.0) / self.mu * self.maxval

    def encode(self, camera: np.ndarray) -> np.ndarray:
        """Joint id ``pitch_bin * bins + yaw_bin`` for camera arrays of shape (..., 2) = [pitch, yaw]."""
        camera = np.asarray(camera, dtype=np.float64)
        if camera.shape[-1:] != (2,):
            raise ValueError(f"camera must have a last axis of 2 ([pitch, yaw]), got shape {camera.shape}")
        bins = self.discretize(camera)
        return bins[..., 0] * self.bins_per_axis + bins[..., 1]

    def decode(self, ids: np.ndarray) -> np.ndarray:
        """Bin-centre camera [pitch, yaw] in degrees for joint ids, shape (..., 2)."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_classes):
            raise ValueError(f"mouse id outside [0, {self.num_classes}): {ids.min()}..{ids.max()}")
        return np.stack([self.undiscretize(ids // self.bins_per_axis), self.undiscretize(ids % self.bins_per_axis)], -1)
