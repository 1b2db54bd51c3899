"""Rebuild a policy from an export: the frozen base from ``config.json``, the trained modules from safetensors.

This is all the evaluation entrypoint needs; it never touches training checkpoints.
"""

from __future__ import annotations

import json
from pathlib import Path

import draccus
import torch
from safetensors.torch import load_file

from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.export.format import EXPORT_FORMAT, sha256_file
from prismatic_cab.models import get_policy


class ExportError(ValueError):
    pass


def load_exported_policy(export_dir: str | Path, device: str | torch.device = "cpu", verify: bool = True):
    export_dir = Path(export_dir)
    manifest_path, config_path = export_dir / "manifest.json", export_dir / "config.json"
    weights = export_dir / "model.safetensors"
    for path in (manifest_path, config_path, weights):
        if not path.is_file():
            raise ExportError(f"{export_dir}: not an export (missing {path.name})")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("format") != EXPORT_FORMAT:
        raise ExportError(f"{manifest_path}: format {manifest.get('format')!r}, expected {EXPORT_FORMAT!r}")
    if verify and sha256_file(weights) != manifest["sha256"]:
        raise ExportError(f"{weights}: sha256 does not match {manifest_path}")
    model_cfg = draccus.decode(ModelConfig, json.loads(config_path.read_text())["model"])
    policy = get_policy(model_cfg, device=device)
    tensors = load_file(str(weights), device=str(device))
    trainable = {n for n, p in policy.named_parameters() if p.requires_grad}
    if set(tensors) != trainable:
        missing, extra = sorted(trainable - set(tensors)), sorted(set(tensors) - trainable)
        raise ExportError(f"{weights}: tensors do not match the model (missing {missing[:3]}, unexpected {extra[:3]})")
    policy.load_state_dict(tensors, strict=False)
    return policy.eval()
