"""Factories: config -> objects, through dict registries that fail loudly on unknown ids (Prismatic style)."""

from __future__ import annotations

from typing import Callable

import torch

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.conf.backbones import BackboneConfig
from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.models.backbone import build_paligemma, build_text_tokenizer, seeded
from prismatic_cab.models.policy import CaBPolicy
from prismatic_cab.models.text import TextTokenizer

#: backbone id -> builder(cfg, device). All PaliGemma variants share one builder today.
BACKBONE_BUILDERS: dict[str, Callable[[BackboneConfig, torch.device | str | None], torch.nn.Module]] = {
    "paligemma-3b-pt-224": build_paligemma,
    "paligemma-tiny": build_paligemma,
    "paligemma-testbed": build_paligemma,
    "paligemma-tiny-wide": build_paligemma,
}


def get_action_tokenizer(cfg: ModelConfig) -> ActionTokenizer:
    a = cfg.actions
    return ActionTokenizer(a.camera_binsize, a.camera_maxval, a.camera_mu)


def get_text_tokenizer(cfg: ModelConfig) -> TextTokenizer:
    return build_text_tokenizer(cfg.backbone)


def get_policy(cfg: ModelConfig, device: torch.device | str | None = None) -> CaBPolicy:
    """The full policy; its new embeddings/heads are initialised from ``backbone.init_seed + 1``."""
    backbone_id = cfg.backbone.backbone_id
    if backbone_id not in BACKBONE_BUILDERS:
        raise ValueError(f"model.backbone.type: unknown id {backbone_id!r}; "
                         f"expected one of {sorted(BACKBONE_BUILDERS)}")
    device = torch.device(device) if device is not None else torch.device("cpu")
    vlm = BACKBONE_BUILDERS[backbone_id](cfg.backbone, device)
    with seeded(cfg.backbone.init_seed + 1, enabled=device.type != "meta"), device:
        policy = CaBPolicy(cfg, vlm, get_action_tokenizer(cfg))
    return policy
