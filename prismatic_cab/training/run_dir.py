"""One training run per run dir: a lock held for the whole run, and no silent reuse of a used folder.

Why: two runs launched into one folder both ran to exit 0 with interleaved ``metrics.jsonl`` and
checkpoints overwriting each other, and a fresh run silently replaced another run's checkpoints,
metrics and config. Rank 0 holds ``run_dir/.lock`` (``fcntl.flock``, released by the kernel when
the process dies, also on NFS where Linux emulates it with POSIX locks) and writes its holder
(host, pid, start time) into it; a second run is refused naming that holder. The file is emptied
on a clean release, so a non-empty lock file whose flock is free is a stale lock of a dead process:
it is taken over with a warning. A fresh start (no ``--resume``) in a folder that holds anything
else is refused unless ``--overwrite true``, which deletes this stack's own files there.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import socket
import time
from pathlib import Path

import torch.distributed as dist

LOCK_NAME = ".lock"
#: what a run writes into its run dir, and so what ``--overwrite true`` deletes (nothing else is touched).
RUN_ARTIFACTS = ("checkpoints", "metrics.jsonl", "config.yaml", "config.json", "wandb")


class RunDirError(ValueError):
    pass


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunDirLock:
    """``fcntl.flock`` on ``run_dir/.lock`` with a json holder record; ``acquire`` raises ``RunDirError`` if held."""

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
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
                and previous["pid"] != os.getpid() and _pid_alive(previous["pid"]):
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


def run_dir_contents(run_dir: Path) -> list[str]:
    """Entries of ``run_dir`` other than its lock file (empty if the folder does not exist)."""
    if not run_dir.is_dir():
        return []
    return sorted(p.name for p in run_dir.iterdir() if p.name != LOCK_NAME)


def prepare_run_dir(run_dir: Path, resume: bool, overwrite: bool) -> list[str]:
    """Refuse a fresh start in a used run dir (unless ``overwrite``, which deletes this stack's files); returns them."""
    contents = run_dir_contents(run_dir)
    if resume or not contents:
        return []
    if not overwrite:
        raise RunDirError(f"{run_dir} is not empty ({', '.join(contents[:4])}{', ...' if len(contents) > 4 else ''}): "
                          f"pass --resume true to continue that run, --overwrite true to start afresh there, "
                          f"or a new --run_dir")
    removed = []
    for name in RUN_ARTIFACTS:
        path = run_dir / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
        else:
            continue
        removed.append(name)
    return removed


def hold_run_dir(run_dir: Path, rank: int, resume: bool, overwrite: bool, log) -> RunDirLock | None:
    """Rank 0 locks and checks ``run_dir``; every rank raises the same ``RunDirError`` if that fails (collective)."""
    lock, error = None, None
    if rank == 0:
        try:
            lock = RunDirLock(run_dir).acquire()
            removed = prepare_run_dir(run_dir, resume, overwrite)
        except (RunDirError, OSError) as err:
            if lock is not None:
                lock.release()
            lock, error = None, f"{err}" if isinstance(err, RunDirError) else f"{run_dir}: {err}"
        else:
            if lock.stale_holder:
                log.warning(f"{lock.path}: took over the stale lock of pid {lock.stale_holder.get('pid')} on host "
                            f"{lock.stale_holder.get('host')} (that run is no longer running)")
            if removed:
                log.warning(f"--overwrite true: deleted {', '.join(removed)} in {run_dir}")
    if dist.is_initialized() and dist.get_world_size() > 1:
        box = [error]
        dist.broadcast_object_list(box, src=0)
        error = box[0]
    if error is not None:
        raise RunDirError(error)
    return lock
