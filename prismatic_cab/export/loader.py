"""Rebuild a policy from an export: the frozen base from ``config.json``, the trained modules from safetensors.

This is all the evaluation entrypoint needs; it never touches training checkpoints.

Refusals name what is wrong: a weights or ``config.json`` hash that does not match the manifest
(an edited ``init_seed`` would silently rebuild another frozen base), and a ``config.json`` that
builds other shapes than the exported tensors (named by the config field that differs from the
config the export was written with), instead of torch's raw ``size mismatch``.
"""

from __future__ import annotations

import json
from pathlib import Path

import draccus
import torch
from safetensors.torch import load_file

from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.export.format import EXPORT_FORMAT, first_difference, sha256_file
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
    manifest, config = _read_json(manifest_path), _read_json(config_path)
    if manifest.get("format") != EXPORT_FORMAT:
        raise ExportError(f"{manifest_path}: format {manifest.get('format')!r}, expected {EXPORT_FORMAT!r}")
    if "model" not in config:
        raise ExportError(f"{config_path}: no 'model' config")
    if verify:
        for path, key in ((weights, "sha256"), (config_path, "config_sha256")):
            if key not in manifest:
                raise ExportError(f"{manifest_path}: no {key} (written by an older exporter); export again")
            if sha256_file(path) != manifest[key]:
                edited = _config_edit(manifest, config) if path == config_path else None
                raise ExportError(f"{path}: sha256 does not match {manifest_path}"
                                  + (f" (edited after export: {edited})" if edited else ""))
    try:
        model_cfg = draccus.decode(ModelConfig, config["model"])
    except (ValueError, TypeError, KeyError, draccus.utils.ParsingError) as err:
        raise ExportError(f"{config_path}: invalid model config ({err.__cause__ or err})") from None
    policy = get_policy(model_cfg, device=device)
    tensors = load_file(str(weights), device=str(device))
    trainable = {n: p for n, p in policy.named_parameters() if p.requires_grad}
    if set(tensors) != set(trainable):
        missing, extra = sorted(set(trainable) - set(tensors)), sorted(set(tensors) - set(trainable))
        raise ExportError(f"{weights}: tensors do not match the model of {config_path.name} (missing {missing[:3]}, "
                          f"unexpected {extra[:3]}){_field_hint(manifest, config)}")
    for name, param in trainable.items():
        if tuple(tensors[name].shape) != tuple(param.shape):
            raise ExportError(f"{weights}: {name} has shape {list(tensors[name].shape)}, but {config_path.name} "
                              f"builds {list(param.shape)}{_field_hint(manifest, config)}")
    policy.load_state_dict(tensors, strict=False)
    return policy.eval()


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ExportError(f"{path}: unreadable ({err})") from None
    if not isinstance(data, dict):
        raise ExportError(f"{path}: expected a json object")
    return data


def _config_edit(manifest: dict, config: dict) -> str | None:
    if "model" not in manifest:
        return None
    return first_difference(manifest["model"], config["model"], "model", ("the export", "config.json"))


def _field_hint(manifest: dict, config: dict) -> str:
    edited = _config_edit(manifest, config)
    return f": {edited}" if edited else ""
