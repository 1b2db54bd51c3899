"""Sharded checkpoints with ``torch.distributed.checkpoint``: saved atomically, resumed exactly.

Layout: ``run_dir/checkpoints/step-NNNNNN/`` holds the DCP shards of the trainable model weights
and the optimizer state, ``train_state.json`` (step, tokens seen, scheduler, loader, world size,
the experiment config) and ``rng-rank<r>.pt`` per rank. A save goes to ``step-NNNNNN.tmp``;
only when every rank has finished does rank 0 write ``COMPLETE``, rename the folder and update
``latest``, then prune to the last N. A run killed mid-save leaves a ``.tmp`` folder that is
never read, so resume falls back to the previous complete checkpoint. Loading refuses missing,
partial or mismatched (different model config, optimizer) checkpoints with a clear error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch
import torch.distributed as dist
import torch.distributed.checkpoint as dcp
from torch.distributed.checkpoint.state_dict import (
    StateDictOptions,
    get_model_state_dict,
    get_optimizer_state_dict,
    set_model_state_dict,
    set_optimizer_state_dict,
)

from prismatic_cab.util.io import atomic_write_json, atomic_write_text

COMPLETE = "COMPLETE"
_MODEL_OPTIONS = StateDictOptions(ignore_frozen_params=True)
# frozen weights are rebuilt from the config (pretrained or seeded), never stored; every trainable key is
# present because the state dict we load into comes from this very model
_LOAD_OPTIONS = StateDictOptions(ignore_frozen_params=True, strict=False)


class CheckpointError(ValueError):
    pass


def step_dir_name(step: int) -> str:
    return f"step-{step:06d}"


def rng_state() -> dict[str, torch.Tensor]:
    state = {"cpu": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state()
    return state


class CheckpointManager:
    def __init__(self, run_dir: str | Path, rank: int, keep_last: int = 2) -> None:
        self.root = Path(run_dir) / "checkpoints"
        self.rank, self.keep_last = rank, keep_last

    # --- save ------------------------------------------------------------------------------------
    def save(self, step: int, model, optimizer, train_state: dict) -> Path:
        final = self.root / step_dir_name(step)
        tmp = final.with_name(final.name + ".tmp")
        if self.rank == 0:
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir(parents=True)
        dist.barrier()
        state = {"model": get_model_state_dict(model, options=_MODEL_OPTIONS),
                 "optim": get_optimizer_state_dict(model, optimizer)}
        dcp.save(state, checkpoint_id=str(tmp))
        torch.save(rng_state(), tmp / f"rng-rank{self.rank}.pt")
        dist.barrier()
        if self.rank == 0:
            atomic_write_json(tmp / "train_state.json", train_state)
            atomic_write_text(tmp / COMPLETE, f"{step}\n")
            if final.exists():
                shutil.rmtree(final)
            tmp.rename(final)
            atomic_write_text(self.root / "latest", final.name + "\n")
            self._prune()
        dist.barrier()
        return final

    def _prune(self) -> None:
        done = sorted(p for p in self.root.glob("step-*") if p.is_dir() and (p / COMPLETE).exists())
        for old in done[: max(0, len(done) - self.keep_last)]:
            shutil.rmtree(old, ignore_errors=True)

    # --- load ------------------------------------------------------------------------------------
    def latest(self) -> Path:
        pointer = self.root / "latest"
        if not pointer.is_file():
            raise CheckpointError(f"--resume: no complete checkpoint in {self.root} (missing {pointer})")
        path = self.root / pointer.read_text().strip()
        validate_checkpoint(path)
        return path

    def load(self, path: Path, model, optimizer) -> dict:
        """Restore model/optimizer shards and this rank's RNG; returns ``train_state.json``."""
        validate_checkpoint(path)
        state = {"model": get_model_state_dict(model, options=_MODEL_OPTIONS),
                 "optim": get_optimizer_state_dict(model, optimizer)}
        try:
            dcp.load(state, checkpoint_id=str(path))
        except Exception as err:  # shape/key mismatches surface here
            raise CheckpointError(f"{path}: cannot be loaded into this model/optimizer ({err})") from err
        result = set_model_state_dict(model, state["model"], options=_LOAD_OPTIONS)
        trainable = {n for n, p in model.named_parameters() if p.requires_grad}
        missing = sorted(set(getattr(result, "missing_keys", [])) & trainable)
        if missing:
            raise CheckpointError(f"{path}: missing trainable weights {missing[:5]}")
        set_optimizer_state_dict(model, optimizer, state["optim"])
        rng_file = path / f"rng-rank{self.rank}.pt"
        if rng_file.is_file():  # absent when resuming onto more ranks than were saved
            rng = torch.load(rng_file, weights_only=True)
            torch.set_rng_state(rng["cpu"])
            if "cuda" in rng and torch.cuda.is_available():
                torch.cuda.set_rng_state(rng["cuda"])
        return read_train_state(path)


def read_train_state(path: Path) -> dict:
    return json.loads((path / "train_state.json").read_text())


def validate_checkpoint(path: Path) -> None:
    if not path.is_dir():
        raise CheckpointError(f"checkpoint not found: {path}")
    missing = [n for n in (COMPLETE, "train_state.json", ".metadata") if not (path / n).is_file()]
    if missing:
        raise CheckpointError(f"{path}: incomplete checkpoint (missing {', '.join(missing)})")


def check_compatible(saved: dict, current: dict, path: Path) -> None:
    """Refuse a checkpoint written for another model config or optimizer, naming the first differing field."""
    for section in ("model", "optimizer_type"):
        a, b = saved.get(section), current.get(section)
        if a != b:
            raise CheckpointError(f"{path}: written for a different {section}: {_first_difference(a, b, section)}")


def _first_difference(a, b, prefix: str) -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return _first_difference(a.get(key), b.get(key), f"{prefix}.{key}")
    return f"{prefix} is {a!r} in the checkpoint, {b!r} now"
