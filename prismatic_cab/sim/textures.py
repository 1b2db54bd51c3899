"""Procedural 16x16 block textures, crack stages, item icons and a 3x5 digit font (all built in code)."""

from __future__ import annotations

import numpy as np

from prismatic_cab.sim.items import BLOCKS, ORE_SPECKLE

TEX = 16


def block_textures(seed: int = 7) -> np.ndarray:
    """(num_block_ids, 16, 16, 3) uint8; index 0 (air) is unused."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((max(BLOCKS) + 1, TEX, TEX, 3), dtype=np.uint8)
    for bid, block in BLOCKS.items():
        name, rgb = block.name, block.rgb
        noise = rng.normal(0, 10, (TEX, TEX, 1))
        base = np.array(rgb, dtype=np.float64)[None, None, :] + noise
        if name == "oak_log":  # vertical bark stripes
            base = base * (0.8 + 0.2 * (np.arange(TEX) % 4 == 0))[None, :, None]
        elif name in ORE_SPECKLE:
            spots = rng.random((TEX, TEX)) < 0.18
            base[spots] = ORE_SPECKLE[name]
        elif name in ("crafting_table", "furnace"):
            base[2:6, 2:14] *= 0.6  # a dark "work surface" / opening band
            base[[0, -1], :] *= 0.7
        tex[bid] = np.clip(base, 0, 255).astype(np.uint8)
    return tex


def crack_masks(stages: int = 10, seed: int = 3) -> np.ndarray:
    """(stages, 16, 16) bool: cracks that grow with mining progress (stage k includes stage k-1)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(TEX * TEX)
    masks = np.zeros((stages, TEX * TEX), dtype=bool)
    for k in range(stages):
        masks[k, order[: int((k + 1) / stages * 0.45 * TEX * TEX)]] = True
    return masks.reshape(stages, TEX, TEX)


_DIGITS = ["111101101101111", "010110010010111", "111001111100111", "111001111001111", "101101111001001",
           "111100111001111", "111100111101111", "111001001001001", "111101111101111", "111101111001111"]
DIGIT_MASKS = np.array([[int(c) for c in d] for d in _DIGITS], dtype=bool).reshape(10, 5, 3)
