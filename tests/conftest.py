"""Shared fixtures: tiny seeded policies and batches built in code (no weights, no network)."""

from __future__ import annotations

import pytest
import torch

from prismatic_cab.conf import (
    BinaryCompletionConfig,
    BPTCompletionConfig,
    HazardCompletionConfig,
    ModelConfig,
    ProgressCompletionConfig,
    SignedDistanceCompletionConfig,
)
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import PolicyBatch, get_policy
from prismatic_cab.models.text import ByteTokenizer

COMPLETIONS = {
    "how-on": lambda: BPTCompletionConfig(how_on=True),
    "how-off": lambda: BPTCompletionConfig(how_on=False),
    "binary": BinaryCompletionConfig,
    "hazard": HazardCompletionConfig,
    "progress": ProgressCompletionConfig,
    "signed-distance": SignedDistanceCompletionConfig,
}


def tiny_config(completion: str = "how-on", **overrides) -> ModelConfig:
    return ModelConfig(completion=COMPLETIONS[completion](), **overrides)


def make_batch(cfg: ModelConfig, batch_size: int = 2, seed: int = 0, t_star: int = 3,
               instructions: tuple[str, ...] = ("Mine an oak log.", "Craft a crafting table.")) -> PolicyBatch:
    """Random frames/actions with event-derived BPT labels around ``t_star``."""
    return synthetic_batch(cfg, ByteTokenizer(), batch_size, seed, t_star, instructions)


@pytest.fixture(scope="module")
def policies():
    """One tiny policy per completion variant, built once per test module."""
    torch.manual_seed(0)
    return {name: get_policy(tiny_config(name)).eval() for name in COMPLETIONS}
