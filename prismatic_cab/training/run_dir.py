"""One training run per run dir: a lock held for the whole run, and no silent reuse of a used folder.

Why: two runs launched into one folder both ran to exit 0 with interleaved ``metrics.jsonl`` and
checkpoints overwriting each other, and a fresh run silently replaced another run's checkpoints,
metrics and config. Rank 0 holds ``run_dir/.lock`` (``fcntl.flock``, released by the kernel when
the process dies, also on NFS where Linux emulates it with POSIX locks) and writes its holder
(host, pid, start time) into it; a second run is refused naming that holder. The file is emptied
on a clean release, so a non-empty lock file whose flock is free is a stale lock of a dead process:
it is taken over with a warning. A fresh start (no ``--resume``) in a folder that holds anything
else is refused unless ``--overwrite true``, which deletes this stack's own files there.

A run dir given as an fsspec URL (``s3://``, ``gs://``, ``memory://``; ``location.py``) has no
flock: there rank 0 holds a lease with a heartbeat instead (``lease.py``), with the same
refusal line and the same stale takeover warning; ``open_run_dir_lock`` picks the kind.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

import torch.distributed as dist

from prismatic_cab.training.location import Location, LocationError

LOCK_NAME = ".lock"
LEASE_NAME = ".lease"  # the lock of a run dir on an object store (lease.py)
#: what a run writes into its run dir, and so what ``--overwrite true`` deletes (nothing else is touched).
RUN_ARTIFACTS = ("checkpoints", "metrics.jsonl", "config.yaml", "config.json", "wandb")


class RunDirError(ValueError):
    pass


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunDirLock:
    """``fcntl.flock`` on ``run_dir/.lock`` with a json holder record; ``acquire`` raises ``RunDirError`` if held."""

    def __init__(self, run_dir: str | Path | Location) -> None:
        self.run_dir = Path(run_dir.local if isinstance(run_dir, Location) else run_dir)
        self.path = self.run_dir / LOCK_NAME
        self._fd: int | None = None
        self.stale_holder: dict | None = None  # the dead holder taken over, if any

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _read(self, fd: int) -> dict | None:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = os.read(fd, 4096).decode("utf-8", "replace").strip()
        if not raw:
            return None
        try:
            holder = json.loads(raw)
        except ValueError:
            return {"host": "?", "pid": "?", "raw": raw[:80]}
        return holder if isinstance(holder, dict) else {"host": "?", "pid": "?", "raw": raw[:80]}

    def acquire(self) -> RunDirLock:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._read(fd) or {}
            os.close(fd)
            raise RunDirError(f"{self.run_dir} is in use by another training run (pid {holder.get('pid', '?')} on "
                              f"host {holder.get('host', '?')}, since {holder.get('started', '?')}); wait for it to "
                              f"finish or use another --run_dir") from None
        previous = self._read(fd)
        host = socket.gethostname()
        if previous and previous.get("host") == host and isinstance(previous.get("pid"), int) \
                and previous["pid"] != os.getpid() and pid_alive(previous["pid"]):
            # flock granted although the recorded holder still runs here: a filesystem without flock semantics
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            raise RunDirError(f"{self.run_dir} is in use by another training run (pid {previous['pid']} on host "
                              f"{host}, still running; this filesystem does not enforce {self.path})")
        self.stale_holder = previous
        record = json.dumps({"host": host, "pid": os.getpid(),
                             "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode()
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, record + b"\n")
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)  # an empty lock file = released cleanly (non-empty + free flock = a dead holder)
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def heartbeat(self, force: bool = False) -> None:
        """Nothing to refresh: the kernel holds a flock for as long as the process lives."""

    def takeover_message(self) -> str:
        holder = self.stale_holder or {}
        return (f"{self.path}: took over the stale lock of pid {holder.get('pid')} on host {holder.get('host')} "
                f"(that run is no longer running)")


def open_run_dir_lock(run_dir: str | Path | Location):
    """The lock of ``run_dir``: a ``RunDirLock`` (flock) for a local folder, a ``RunDirLease`` for an fsspec URL."""
    where = Location(run_dir).require_writable()
    if where.local is not None:
        return RunDirLock(where.local)
    from prismatic_cab.training.lease import RunDirLease  # lease.py imports this module

    return RunDirLease(where)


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


def hold_run_dir(run_dir: str | Path | Location, rank: int, resume: bool, overwrite: bool, log):
    """Rank 0 locks and checks ``run_dir``; every rank raises the same ``RunDirError`` if that fails (collective).

    Returns rank 0's ``RunDirLock``/``RunDirLease`` (None on the other ranks)."""
    lock, error = None, None
    if rank == 0:
        try:
            lock = open_run_dir_lock(run_dir).acquire()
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
