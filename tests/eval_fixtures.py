"""Test-side builders for evaluation: tiny exports written from seeded random policies (no training).

An export made here goes through ``prismatic_cab.export.exporter.write_export``, the same writer the
checkpoint exporter uses, so evaluation tests load real export folders.
"""

from __future__ import annotations

from pathlib import Path

import torch

from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.export.exporter import trainable_state, write_export
from prismatic_cab.models import get_policy


def make_export(out: Path, cfg, seed: int = 0, jpeg_quality: int | None = 90) -> Path:
    """A tiny random policy of model config ``cfg`` written as an export folder."""
    torch.manual_seed(seed)
    policy = get_policy(cfg)
    with torch.no_grad():  # random heads that differ per seed, so posteriors are not uniform
        for name, p in policy.named_parameters():
            if p.requires_grad and p.dim() == 2:
                p.normal_(0.0, 0.2, generator=torch.Generator().manual_seed(seed * 7919 + len(name)))
    prep = FramePreprocessing(policy.vlm.config.vision_config.image_size, jpeg_quality)
    write_export(policy, trainable_state(policy), prep, out, {"source": f"random tiny policy, seed {seed}"})
    return Path(out)
