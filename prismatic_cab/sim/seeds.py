"""Seed ranges of every episode the stack generates, disjoint by purpose (asserted where seeds are made).

Training/demo data, the dev bank and the test side (test bank and closed-loop E2) draw episode
seeds from non-overlapping half-open ranges, so no evaluation episode can replay a training
layout and dev calibration never sees a test episode. Seeds inside a range follow LeRobot's
``start_seed + i``: episode i of a run with base seed S gets ``start + S * RUN_STRIDE + i``.
"""

from __future__ import annotations

#: purpose -> [start, stop)
SEED_RANGES: dict[str, tuple[int, int]] = {
    "train": (0, 1_000_000_000),
    "dev": (1_000_000_000, 1_500_000_000),
    "test": (2_000_000_000, 2_400_000_000),
    "e2": (2_400_000_000, 2_800_000_000),  # closed-loop test episodes: the test side, apart from the bank
}
#: episodes per (purpose, base seed); base seeds are separated by this much inside a range
RUN_STRIDE = 100_000


def check_seed(seed: int, purpose: str) -> int:
    """``seed`` if it lies in ``purpose``'s range, else a clear error naming both."""
    if purpose not in SEED_RANGES:
        raise ValueError(f"unknown seed purpose {purpose!r}; expected one of {list(SEED_RANGES)}")
    lo, hi = SEED_RANGES[purpose]
    if not lo <= int(seed) < hi:
        raise ValueError(f"seed {seed} is outside the {purpose} seed range [{lo}, {hi})")
    return int(seed)


def episode_seed(purpose: str, base_seed: int, index: int) -> int:
    """Seed of episode ``index`` of a run with ``base_seed`` (``start + base_seed * RUN_STRIDE + index``)."""
    if purpose not in SEED_RANGES:
        raise ValueError(f"unknown seed purpose {purpose!r}; expected one of {list(SEED_RANGES)}")
    if not 0 <= int(index) < RUN_STRIDE:
        raise ValueError(f"episode index {index} outside [0, {RUN_STRIDE})")
    if int(base_seed) < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {base_seed}")
    return check_seed(SEED_RANGES[purpose][0] + int(base_seed) * RUN_STRIDE + int(index), purpose)
