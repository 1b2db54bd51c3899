"""Sharded checkpoints with ``torch.distributed.checkpoint``: saved atomically, verified, resumed exactly.

Layout: ``run_dir/checkpoints/step-NNNNNN/`` holds the DCP shards of the trainable model weights,
the optimizer state and the registered ``Stateful`` objects (loader, scheduler, step counters),
``train_state.json`` (step, world size, the experiment config: what export and the resume checks
read), ``rng-rank<r>.pt`` per rank and ``checksums.json`` (size + SHA-256 of every file). A save
goes to ``step-NNNNNN.tmp``; only when every rank has finished does rank 0 write ``COMPLETE``,
rename the folder and update ``latest``, then prune to the last N. A run killed mid-save leaves a
``.tmp`` folder that is never read, so resume falls back to the previous complete checkpoint.

A run dir given as an fsspec URL (``location.py``) has no atomic rename (on S3/GCS a rename copies
every object): there the save writes ``step-NNNNNN/`` in place (after deleting a partial one),
then ``checksums.json``, then ``COMPLETE``, and writing ``latest`` -- one PUT -- is the commit. A
run killed mid-save leaves a step folder without ``COMPLETE``/``checksums.json`` that ``latest``
does not name and that ``validate_checkpoint`` refuses if asked for by name. DCP reads and
writes it through ``FsspecReader``/``FsspecWriter``; local folders keep ``FileSystemWriter``.

Every failure is one line naming the checkpoint: missing, partial, corrupted (checksums),
mismatched (model config, optimizer), unreadable (DCP's ``CheckpointException`` is a
``BaseException`` and is caught by name), and a save that runs out of disk space says how much
was free and how much the last checkpoint took. Nothing non-finite is ever written.
"""

from __future__ import annotations

import errno
import json
import re
import shutil
from pathlib import Path

import torch
import torch.distributed as dist
import torch.distributed.checkpoint as dcp
from torch.distributed.checkpoint import CheckpointException
from torch.distributed.checkpoint.default_planner import DefaultLoadPlanner
from torch.distributed.checkpoint.state_dict import (
    StateDictOptions,
    get_model_state_dict,
    get_optimizer_state_dict,
    set_model_state_dict,
    set_optimizer_state_dict,
)

from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.training.checksums import ChecksumError, describe, files_written_by, verify_share, write_checksums
from prismatic_cab.training.location import Location
from prismatic_cab.training.nonfinite import NonFiniteError, nonfinite_state

COMPLETE = "COMPLETE"
STEP_NAME = re.compile(r"step-\d{6}")
_MODEL_OPTIONS = StateDictOptions(ignore_frozen_params=True)
# frozen weights are rebuilt from the config (pretrained or seeded), never stored; every trainable key is
# present because the state dict we load into comes from this very model
_LOAD_OPTIONS = StateDictOptions(ignore_frozen_params=True, strict=False)
_MB = 1 << 20
log = get_overwatch("checkpoint")


class CheckpointError(ValueError):
    pass


class SafeLoadPlanner(DefaultLoadPlanner):
    """DCP's default planner, but non-tensor entries (optimizer param groups) are unpickled with ``weights_only``."""

    def load_bytes(self, read_item, value) -> None:
        obj = torch.load(value, weights_only=True)
        if self.flatten_state_dict:
            from torch.distributed.checkpoint._traverse import set_element

            set_element(self.original_state_dict, self.mappings[read_item.dest_index.fqn], obj)
        else:
            self.state_dict[read_item.dest_index.fqn] = obj


def step_dir_name(step: int) -> str:
    return f"step-{step:06d}"


def rng_state() -> dict[str, torch.Tensor]:
    state = {"cpu": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state()
    return state


def one_line(err: BaseException) -> str:
    """A one-line summary of an error; for DCP's ``CheckpointException`` the first rank's underlying error."""
    if isinstance(err, CheckpointException):
        failures = getattr(err, "failures", {}) or {}
        for rank, failure in sorted(failures.items()):
            inner = failure[0] if isinstance(failure, tuple) else failure
            return f"rank {rank}: {one_line(inner)}"
        return type(err).__name__
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[-1] if text else ''}".rstrip(": ")


def _no_space(err: BaseException) -> bool:
    seen = set()
    stack = [err]
    while stack:
        e = stack.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if "No space left" in str(e) or "unexpected pos" in str(e):  # torch.save's zip writer on a full disk
            return True
        if isinstance(e, CheckpointException):
            stack += [f[0] if isinstance(f, tuple) else f for f in (getattr(e, "failures", {}) or {}).values()]
        stack += [e.__cause__, e.__context__]
    return False


def _mb(n: int) -> str:
    return f"{n / _MB:.1f}"


def folder_bytes(path: Location | Path) -> int:
    return Location(path).tree_bytes()


def free_bytes(root: Location) -> int | None:
    """Free space where a local run dir lives; None on an object store (there is no such number)."""
    return shutil.disk_usage(root.local).free if root.local is not None else None


def _collective(value):
    """All ranks' ``value`` (a list of one element per rank); no process group: just ours."""
    if not dist.is_initialized() or dist.get_world_size() == 1:
        return [value]
    out = [None] * dist.get_world_size()
    dist.all_gather_object(out, value)
    return out


class CheckpointManager:
    def __init__(self, run_dir: str | Path | Location, rank: int, keep_last: int = 2) -> None:
        self.root = Location(run_dir) / "checkpoints"
        self.rank, self.keep_last = rank, keep_last

    # --- save ------------------------------------------------------------------------------------
    def _last_size(self) -> int | None:
        pointer = self.root / "latest"
        if not pointer.is_file():
            return None
        name = pointer.read_text().strip()
        return folder_bytes(self.root / name) if STEP_NAME.fullmatch(name) else None

    def save(self, step: int, model, optimizer, stateful: dict, train_state: dict) -> Location:
        """Write checkpoint ``step`` (collective). Raises ``CheckpointError``/``NonFiniteError``; ``latest`` stays.

        Locally into ``step-NNNNNN.tmp``, renamed when complete; on a URL into ``step-NNNNNN`` itself (no
        atomic rename there): either way ``latest`` is written last and only for a complete folder."""
        bad = nonfinite_state(model, optimizer)
        if bad:
            raise NonFiniteError(f"step {step}: non-finite values in {', '.join(bad[:3])}"
                                 f"{' and more' if len(bad) > 3 else ''}; checkpoint not written")
        final = self.root / step_dir_name(step)
        tmp = final.with_name(final.name + ".tmp") if self.root.renames_atomically else final
        last = None
        if self.rank == 0:
            last = self._last_size()
            self.root.mkdir()
            free = free_bytes(self.root)
            if last is not None and free is not None and free < last:
                log.warning(f"{self.root}: {_mb(free)} MB free, less than the last checkpoint's {_mb(last)} MB: "
                            f"saving step {step} may run out of space")
            tmp.rm(ignore_errors=True)
            tmp.mkdir(exist_ok=False)
        if dist.is_initialized():
            dist.barrier()
        error, files = None, {}
        try:
            state = {"model": get_model_state_dict(model, options=_MODEL_OPTIONS),
                     "optim": get_optimizer_state_dict(model, optimizer), **stateful}
            dcp.save(state, checkpoint_id=str(tmp), **tmp.dcp_writer())
            with (tmp / f"rng-rank{self.rank}.pt").target("wb") as target:
                torch.save(rng_state(), target)
            if self.rank == 0:
                (tmp / "train_state.json").write_json(train_state)
            files = describe(files_written_by(tmp, self.rank))
        except (Exception, CheckpointException) as err:  # CheckpointException is a BaseException
            error = (one_line(err), _no_space(err))
        results = _collective((error, files))
        message = None
        if self.rank == 0:
            errors = [e for e, _ in results if e is not None]
            try:
                if not errors:
                    write_checksums(tmp, {k: v for _, f in results for k, v in f.items()})
                    (tmp / COMPLETE).write_text(f"{step}\n")
                    if tmp != final:
                        final.rm()
                        tmp.rename(final)
                    (self.root / "latest").write_text(final.name + "\n")  # the commit
                    self._prune()
            except OSError as err:
                errors = [(one_line(err), _no_space(err))]
            if errors:
                tmp.rm(ignore_errors=True)
                message = self._save_error(step, errors)
        message = _collective(message)[0]  # rank 0's verdict, on every rank
        if message is not None:
            raise CheckpointError(message)
        return final

    def _save_error(self, step: int, errors: list[tuple[str, bool]]) -> str:
        where = self.root.parent
        if any(full for _, full in errors):
            free = free_bytes(self.root) if self.root.exists() else 0
            last = self._last_size()
            took = f"the last checkpoint took {_mb(last)} MB" if last is not None else "no earlier checkpoint"
            space = f"{_mb(free)} MB free" if free is not None else "an object store: free space unknown"
            return f"checkpoint step {step} could not be written to {where}: no space left ({space}, {took})"
        return f"checkpoint step {step} could not be written to {where}: {errors[0][0]}"

    def _prune(self) -> None:
        done = [p for p in self.root.glob("step-*") if p.is_dir() and (p / COMPLETE).exists()]
        for old in done[: max(0, len(done) - self.keep_last)]:
            old.rm(ignore_errors=True)

    # --- load ------------------------------------------------------------------------------------
    def latest(self) -> Location:
        pointer = self.root / "latest"
        if not pointer.is_file():
            raise CheckpointError(f"--resume: no complete checkpoint in {self.root} (missing {pointer})")
        path = resolve_latest(pointer)
        validate_checkpoint(path)
        return path

    def load(self, path: Location, model, optimizer, stateful: dict, world_size: int) -> dict:
        """Verify, then restore model/optimizer shards, the ``Stateful`` objects and this rank's RNG (collective).

        Returns ``train_state.json``."""
        path = Location(path, "checkpoint")
        validate_checkpoint(path)
        verify_checkpoint(path, self.rank, world_size)
        train_state = read_train_state(path)
        state = {"model": get_model_state_dict(model, options=_MODEL_OPTIONS),
                 "optim": get_optimizer_state_dict(model, optimizer), **stateful}
        try:
            dcp.load(state, checkpoint_id=str(path), planner=SafeLoadPlanner(), **path.dcp_reader())
        except (Exception, CheckpointException) as err:  # shape/key mismatches and unreadable shards surface here
            raise CheckpointError(f"{path}: cannot be loaded into this model/optimizer ({one_line(err)})") from None
        result = set_model_state_dict(model, state["model"], options=_LOAD_OPTIONS)
        trainable = {n for n, p in model.named_parameters() if p.requires_grad}
        missing = sorted(set(result.missing_keys) & trainable)
        if missing:
            raise CheckpointError(f"{path}: missing trainable weights {missing[:5]}")
        set_optimizer_state_dict(model, optimizer, state["optim"])
        rng_file = path / f"rng-rank{self.rank}.pt"
        saved_world = int(train_state["world_size"])
        if self.rank < saved_world:  # ranks beyond the saved world size start fresh RNG streams
            if not rng_file.is_file():
                raise CheckpointError(f"{rng_file}: missing (rank {self.rank} of the {saved_world} that saved it); "
                                      f"resuming without it would not be exact")
            with rng_file.target("rb") as source:
                rng = torch.load(source, weights_only=True)
            torch.set_rng_state(rng["cpu"])
            if "cuda" in rng and torch.cuda.is_available():
                torch.cuda.set_rng_state(rng["cuda"])
        bad = nonfinite_state(model, optimizer)
        if bad:
            raise CheckpointError(f"{path}: non-finite values in {', '.join(bad[:3])}")
        return train_state


def resolve_latest(pointer: Location | Path) -> Location:
    """``checkpoints/latest`` -> the step folder it names, which must be a ``step-NNNNNN`` of the same run."""
    pointer = Location(pointer, "checkpoint")
    name = pointer.read_text().strip()
    if not STEP_NAME.fullmatch(name):
        raise CheckpointError(f"{pointer}: expected the name of a step folder of this run (e.g. step-000002), "
                              f"got {name!r}")
    return pointer.parent / name


def verify_checkpoint(path: Location | Path, rank: int = 0, world_size: int = 1) -> None:
    """Check every file against ``checksums.json``; a collective when ``world_size`` > 1 (files split by rank)."""
    try:
        problem = verify_share(path, rank, world_size)
    except ChecksumError as err:
        problem = str(err)
    problems = [p for p in (_collective(problem) if world_size > 1 else [problem]) if p]
    if problems:
        raise CheckpointError(f"corrupt checkpoint: {problems[0]}")


def read_train_state(path: Location | Path) -> dict:
    file = Location(path, "checkpoint") / "train_state.json"
    try:
        state = json.loads(file.read_text())
    except OSError as err:
        raise CheckpointError(f"{file}: cannot be read ({err.strerror or type(err).__name__})") from None
    except ValueError as err:
        raise CheckpointError(f"{file}: not valid JSON ({err}); the file is truncated or damaged") from None
    if not isinstance(state, dict) or not {"step", "world_size", "config"} <= set(state):
        raise CheckpointError(f"{file}: expected a json object with step, world_size and config")
    return state


def validate_checkpoint(path: Location | Path) -> None:
    path = Location(path, "checkpoint")
    if not path.is_dir():
        raise CheckpointError(f"checkpoint not found: {path}")
    missing = [n for n in (COMPLETE, "train_state.json", ".metadata", "checksums.json") if not (path / n).is_file()]
    if missing:
        raise CheckpointError(f"{path}: incomplete checkpoint (missing {', '.join(missing)})")


def check_compatible(saved: dict, current: dict, path: Location | Path) -> None:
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
