"""Checkpoint -> ``model.safetensors`` (trainable modules only) + ``config.json`` + ``manifest.json``.

Runs offline on a CPU with no process group (DCP's ``no_dist`` load reassembles the shards). The
frozen vision tower and text embedding/head are *not* exported: ``config.json`` says how to
rebuild them (pretrained weights, or the tiny config's seeded init). Every file is written under a
temporary name and renamed; the manifest (with the weights' sha256) is written last.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import draccus
import torch
import torch.distributed.checkpoint as dcp
from safetensors.torch import save_file

from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.export.format import EXPORT_FORMAT, sha256_file
from prismatic_cab.models import get_policy
from prismatic_cab.training.checkpoint import read_train_state, validate_checkpoint
from prismatic_cab.util.io import atomic_write_json


def training_preprocessing(cfg: TrainConfig) -> FramePreprocessing:
    """The frame preprocessing the run trained on (from its shard manifest), so evaluation repeats it."""
    root = Path(cfg.shard_root)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"{manifest}: the training data's manifest is needed to record its frame "
                                "preprocessing in the export (frame size, JPEG quality)")
    return FramePreprocessing.from_manifest(json.loads(manifest.read_text()), str(manifest))


def trainable_state(policy) -> dict[str, torch.Tensor]:
    names = {n for n, p in policy.named_parameters() if p.requires_grad}
    return {k: v for k, v in policy.state_dict().items() if k in names}


def export_checkpoint(checkpoint: str | Path, out: str | Path) -> dict:
    checkpoint, out = Path(checkpoint), Path(out)
    if checkpoint.name == "latest" and checkpoint.is_file():
        checkpoint = checkpoint.parent / checkpoint.read_text().strip()
    validate_checkpoint(checkpoint)
    train_state = read_train_state(checkpoint)
    cfg = draccus.decode(TrainConfig, train_state["config"])
    policy = get_policy(cfg.model, device="cpu")
    state = {"model": trainable_state(policy)}
    with warnings.catch_warnings():  # "no process group: loading in a single process" is the point here
        warnings.simplefilter("ignore", UserWarning)
        dcp.load(state, checkpoint_id=str(checkpoint), no_dist=True)
    return write_export(policy, state["model"], training_preprocessing(cfg), out,
                        {"source_checkpoint": str(checkpoint.resolve()), "step": train_state["step"]})


def write_export(policy, trained: dict[str, torch.Tensor], preprocessing: FramePreprocessing, out: str | Path,
                 source: dict) -> dict:
    """Write an export of ``policy``'s trainable tensors ``trained``; ``source`` says where they came from."""
    out = Path(out)
    cfg_model = policy.cfg
    tensors = {k: v.detach().contiguous() for k, v in trained.items()}
    out.mkdir(parents=True, exist_ok=True)
    weights = out / "model.safetensors"
    tmp = out / ".model.safetensors.tmp"
    save_file(tensors, str(tmp), metadata={"format": EXPORT_FORMAT})
    tmp.replace(weights)
    atomic_write_json(out / "config.json", {"model": draccus.encode(cfg_model), "format": EXPORT_FORMAT,
                                            "preprocessing": preprocessing.to_json()})
    groups = policy.module_groups()
    manifest = {
        "format": EXPORT_FORMAT,
        **source,
        "backbone": cfg_model.backbone.backbone_id,
        "completion": cfg_model.completion.head_id,
        "trainable_modules": [name for name, m in groups.items() if any(p.requires_grad for p in m.parameters())],
        "rebuilt_from_config": [name for name, m in groups.items() if not any(p.requires_grad for p in m.parameters())],
        "tensors": {k: {"shape": list(v.shape), "dtype": str(v.dtype).removeprefix("torch.")}
                    for k, v in tensors.items()},
        "num_parameters": sum(v.numel() for v in tensors.values()),
        "sha256": sha256_file(weights),
    }
    atomic_write_json(out / "manifest.json", manifest)
    return manifest
