"""One training run per run dir: a lock held for the whole run, and no silent reuse of a used folder.

Why: two runs launched into one folder both ran to exit 0 with interleaved ``metrics.jsonl`` and
checkpoints overwriting each other, and a fresh run silently replaced another run's checkpoints,
metrics and config. Rank 0 holds ``run_dir/.lock`` for the whole run; a second run is refused
naming the holder (host, pid, start), and the stale lock of a dead process is taken over with a
warning. A fresh start (no ``--resume``) in a folder that holds anything else is refused unless
``--overwrite true``, which deletes this stack's own files there.

The lock itself is ``util/folder_lock.py`` (shared with evaluation's output folders, which must
not import training code): ``RunDirLock`` is its flock in training's words (``RunDirError``,
"another training run", ``--run_dir``). A run dir given as an fsspec URL (``s3://``, ``gs://``,
``memory://``; ``location.py``) has no flock: there rank 0 holds a lease with a heartbeat instead
(``lease.py``), stale after ``--lease_timeout_s``; ``open_run_dir_lock`` picks the kind. This
module imports ``lease.py``, never the other way round.
"""

from __future__ import annotations

from pathlib import Path

import torch.distributed as dist

from prismatic_cab.training.lease import RunDirLease
from prismatic_cab.training.location import Location, LocationError
from prismatic_cab.util.folder_lock import LEASE_NAME, LEASE_TIMEOUT_S, LOCK_NAME, FolderLock, Wording, pid_alive

__all__ = ["LEASE_NAME", "LOCK_NAME", "RUN_ARTIFACTS", "RunDirError", "RunDirLock", "hold_run_dir",
           "open_run_dir_lock", "pid_alive", "prepare_run_dir", "run_dir_contents"]

#: what a run writes into its run dir, and so what ``--overwrite true`` deletes (nothing else is touched).
RUN_ARTIFACTS = ("checkpoints", "metrics.jsonl", "config.yaml", "config.json", "wandb")


class RunDirError(ValueError):
    pass


#: the lock's refusal lines as training has always said them
RUN_DIR = Wording("training run", "--run_dir", "run-dir lease", RunDirError)


class RunDirLock(FolderLock):
    """``fcntl.flock`` on ``run_dir/.lock`` with a json holder record; ``acquire`` raises ``RunDirError`` if held."""

    def __init__(self, run_dir: str | Path | Location) -> None:
        super().__init__(run_dir, RUN_DIR)


def open_run_dir_lock(run_dir: str | Path | Location, lease_timeout_s: float = LEASE_TIMEOUT_S):
    """The lock of ``run_dir``: a ``RunDirLock`` (flock) for a local folder, a ``RunDirLease`` for an fsspec URL."""
    where = Location(run_dir).require_writable()
    if where.local is not None:
        return RunDirLock(where.local)
    return RunDirLease(where, RUN_DIR, lease_timeout_s)


def run_dir_contents(run_dir: str | Path | Location) -> list[str]:
    """Entries of ``run_dir`` other than its lock or lease file (empty if the folder does not exist)."""
    return [n for n in Location(run_dir).listdir() if n not in (LOCK_NAME, LEASE_NAME)]


def prepare_run_dir(run_dir: str | Path | Location, resume: bool, overwrite: bool) -> list[str]:
    """Refuse a fresh start in a used run dir (unless ``overwrite``, which deletes this stack's files); returns them."""
    run_dir = Location(run_dir)
    contents = run_dir_contents(run_dir)
    if resume or not contents:
        return []
    if not overwrite:
        raise RunDirError(f"{run_dir} is not empty ({', '.join(contents[:4])}{', ...' if len(contents) > 4 else ''}): "
                          f"pass --resume true to continue that run, --overwrite true to start afresh there, "
                          f"or a new --run_dir")
    return [name for name in RUN_ARTIFACTS if (run_dir / name).rm()]


def hold_run_dir(run_dir: str | Path | Location, rank: int, resume: bool, overwrite: bool, log,
                 lease_timeout_s: float = LEASE_TIMEOUT_S):
    """Rank 0 locks and checks ``run_dir``; every rank raises the same ``RunDirError`` if that fails (collective).

    ``lease_timeout_s`` (``--lease_timeout_s``): when the lease of a URL run dir counts as stale.
    Returns rank 0's ``RunDirLock``/``RunDirLease`` (None on the other ranks)."""
    lock, error = None, None
    if rank == 0:
        try:
            lock = open_run_dir_lock(run_dir, lease_timeout_s).acquire()
            removed = prepare_run_dir(run_dir, resume, overwrite)
        except (RunDirError, LocationError, OSError) as err:
            if lock is not None:
                lock.release()
            lock, error = None, f"{err}" if isinstance(err, ValueError) else f"{run_dir}: {err}"
        else:
            if lock.stale_holder:
                log.warning(lock.takeover_message())
            if removed:
                log.warning(f"--overwrite true: deleted {', '.join(removed)} in {run_dir}")
    if dist.is_initialized() and dist.get_world_size() > 1:
        box = [error]
        dist.broadcast_object_list(box, src=0)
        error = box[0]
    if error is not None:
        raise RunDirError(error)
    return lock
