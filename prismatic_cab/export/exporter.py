"""Checkpoint -> ``model.safetensors`` (trainable modules only) + ``config.json`` + ``manifest.json``.

Runs offline on a CPU with no process group (DCP's ``no_dist`` load reassembles the shards). The
frozen vision tower and text embedding/head are *not* exported: ``config.json`` says how to
rebuild them (pretrained weights, or the tiny config's seeded init). Every file is written under a
temporary name and renamed; the manifest (with the sha256 of the weights *and* of ``config.json``,
which decides the frozen base, and a copy of the model config) is written last.

The checkpoint is verified against its ``checksums.json`` before it is read, a shard DCP cannot
read is one ``CheckpointError`` line (DCP's ``CheckpointException`` is a ``BaseException``), and
non-finite weights are refused rather than exported. The checkpoint (and the training data's
manifest) may be an fsspec URL, e.g. a run dir on ``s3://`` (``training/location.py``); the
export itself is written to a local folder. ``config.json`` records the training's wandb run id (the
checkpoint's train state's, ``training/wandb_run.py``), or null: which curve the weights came from.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import draccus
import torch
import torch.distributed.checkpoint as dcp
from safetensors.torch import save_file
from torch.distributed.checkpoint import CheckpointException

from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.shards.storage import ShardFolder
from prismatic_cab.export.format import EXPORT_FORMAT, sha256_file
from prismatic_cab.models import get_policy
from prismatic_cab.training.checkpoint import (
    CheckpointError,
    SafeLoadPlanner,
    one_line,
    read_train_state,
    resolve_latest,
    validate_checkpoint,
    verify_checkpoint,
)
from prismatic_cab.training.location import Location
from prismatic_cab.util.io import atomic_write_json


def training_preprocessing(cfg: TrainConfig) -> FramePreprocessing:
    """The frame preprocessing the run trained on (from its shard manifest), so evaluation repeats it."""
    root = ShardFolder(cfg.shard_root)
    manifest = root.path("manifest.json")
    if not root.exists("manifest.json"):
        raise FileNotFoundError(f"{manifest}: the training data's manifest is needed to record its frame "
                                "preprocessing in the export (frame size, JPEG quality)")
    return FramePreprocessing.from_manifest(root.read_json("manifest.json"), manifest)


def trainable_state(policy) -> dict[str, torch.Tensor]:
    names = {n for n, p in policy.named_parameters() if p.requires_grad}
    return {k: v for k, v in policy.state_dict().items() if k in names}


def export_checkpoint(checkpoint: str | Path | Location, out: str | Path) -> dict:
    checkpoint, out = Location(checkpoint, "checkpoint"), Path(out)
    if checkpoint.name == "latest" and checkpoint.is_file():
        checkpoint = resolve_latest(checkpoint)
    validate_checkpoint(checkpoint)
    verify_checkpoint(checkpoint)
    train_state = read_train_state(checkpoint)
    cfg = draccus.decode(TrainConfig, train_state["config"])
    policy = get_policy(cfg.model, device="cpu")
    state = {"model": trainable_state(policy)}
    try:
        with warnings.catch_warnings():  # "no process group: loading in a single process" is the point here
            warnings.simplefilter("ignore", UserWarning)
            dcp.load(state, checkpoint_id=str(checkpoint), no_dist=True, planner=SafeLoadPlanner(),
                     **checkpoint.dcp_reader())
    except (Exception, CheckpointException) as err:  # CheckpointException is a BaseException
        raise CheckpointError(f"{checkpoint}: cannot be read ({one_line(err)})") from None
    bad = [k for k, v in state["model"].items() if not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"{checkpoint}: non-finite values in {', '.join(bad[:3])}; not exported")
    # checkpoints written before the wandb run id was recorded have no key: no run is known for them
    wandb_run_id = train_state["wandb_run_id"] if "wandb_run_id" in train_state else None
    return write_export(policy, state["model"], training_preprocessing(cfg), out,
                        {"source_checkpoint": checkpoint.resolve(), "step": train_state["step"]},
                        wandb_run_id=wandb_run_id)


def write_export(policy, trained: dict[str, torch.Tensor], preprocessing: FramePreprocessing, out: str | Path,
                 source: dict, wandb_run_id: str | None = None) -> dict:
    """Write an export of ``policy``'s trainable tensors ``trained``; ``source`` says where they came from,
    ``wandb_run_id`` the wandb run of their training (None: none, e.g. an untrained policy)."""
    out = Path(out)
    cfg_model = policy.cfg
    tensors = {k: v.detach().contiguous() for k, v in trained.items()}
    out.mkdir(parents=True, exist_ok=True)
    weights = out / "model.safetensors"
    tmp = out / ".model.safetensors.tmp"
    save_file(tensors, str(tmp), metadata={"format": EXPORT_FORMAT})
    tmp.replace(weights)
    atomic_write_json(out / "config.json", {"model": draccus.encode(cfg_model), "format": EXPORT_FORMAT,
                                            "preprocessing": preprocessing.to_json(), "wandb_run_id": wandb_run_id})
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
        "model": draccus.encode(cfg_model),
        "sha256": sha256_file(weights),
        "config_sha256": sha256_file(out / "config.json"),
    }
    atomic_write_json(out / "manifest.json", manifest)
    return manifest
