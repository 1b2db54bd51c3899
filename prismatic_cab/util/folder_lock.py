"""One writer per folder: a lock held while a folder is written, shared by training run dirs and evaluation outputs.

Why: two training runs launched into one run dir interleaved ``metrics.jsonl`` and overwrote each
other's checkpoints; two E2 runs into one results folder both appended to ``episodes.jsonl`` (16
lines for 8 episodes). Training (``training/run_dir.py``) and evaluation (E1, E2, bank builds)
take the same lock from here; evaluation must never import training code, hence ``util``.

- A local folder: ``FolderLock`` holds ``fcntl.flock`` on ``folder/.lock`` (released by the kernel
  when the process dies, also on NFS where Linux emulates it with POSIX locks) and writes its
  holder (host, pid, start time) into it; a second writer is refused naming that holder. The file
  is emptied on a clean release, so a non-empty lock file whose flock is free is the stale lock of
  a dead process: it is taken over (``stale_holder``, ``takeover_message``).
- An fsspec URL (``s3://``, ``gs://``, ``memory://``; ``location.py``) has no flock: ``FolderLease``
  writes ``folder/.lease`` -- host, pid, start time, a random token and a heartbeat time -- and
  the holder refreshes the heartbeat (``heartbeat``; at most every ``HEARTBEAT_EVERY_S`` unless
  forced). A second writer is refused while the heartbeat is younger than the timeout (15 minutes
  by default, training's ``--lease_timeout_s``); an older lease, or one of a pid that no longer
  runs on this same host, is stale and taken over. A clean end deletes the lease. There is no
  compare-and-swap on an object store: two writers starting within the same second may both read
  "no lease"; each re-reads its record right after writing it and every heartbeat checks its own
  token, so the loser stops with one line at its next heartbeat at the latest. Clocks of different
  hosts are compared, so their skew must stay well below the timeout.

The refusal lines name the folder, the holder's pid, host and start, and the way out; their words
(who holds it, which flag picks another folder, which error class) come from a ``Wording``, so
training keeps its own lines (``RunDirError``, "another training run", ``--run_dir``).

``hold_output_folder(path)`` is evaluation's entry: a context manager holding the lock of a local
output folder while it is written. It is re-entrant within one process (an E2 run inside an
entrypoint that already holds its ``--out`` takes nothing twice); URLs are refused there, since
evaluation writes local folders only.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.util.location import Location

LOCK_NAME = ".lock"
LEASE_NAME = ".lease"  # the lock of a folder on an object store
#: a lease whose heartbeat is older than this (seconds) belongs to a writer that is gone (training: --lease_timeout_s)
LEASE_TIMEOUT_S = 15 * 60
#: between forced refreshes, the heartbeat is written at most this often (seconds)
HEARTBEAT_EVERY_S = 60


class FolderInUseError(ValueError):
    """An output folder held by another writer (a refusal: one ``error:`` line, exit code 2)."""


@dataclass(frozen=True)
class Wording:
    """Who the lock's refusal lines say holds a folder, which flag picks another one, and what they raise."""

    user: str                      # "another <user>": "training run", "writer"
    flag: str                      # the option that names the folder: "--run_dir", "--out"
    lease: str                     # what a lost lease is called: "run-dir lease", "folder lease"
    error: type[ValueError] = FolderInUseError


#: evaluation's output folders (E1, E2, banks)
OUTPUT = Wording("writer", "--out", "folder lease")


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _parse_holder(raw: str) -> dict | None:
    raw = raw.strip()
    if not raw:
        return None
    try:
        holder = json.loads(raw)
    except ValueError:
        return {"host": "?", "pid": "?", "raw": raw[:80]}
    return holder if isinstance(holder, dict) else {"host": "?", "pid": "?", "raw": raw[:80]}


def _seconds(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else f"{t:g}"


def _stamp(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(t))


class FolderLock:
    """``fcntl.flock`` on ``folder/.lock`` with a json holder record; ``acquire`` raises ``wording.error`` if held."""

    def __init__(self, folder: str | Path | Location, wording: Wording = OUTPUT) -> None:
        self.run_dir = Path(folder.local if isinstance(folder, Location) else folder)
        self.path = self.run_dir / LOCK_NAME
        self.wording = wording
        self._fd: int | None = None
        self.stale_holder: dict | None = None  # the dead holder taken over, if any

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _read(self, fd: int) -> dict | None:
        os.lseek(fd, 0, os.SEEK_SET)
        return _parse_holder(os.read(fd, 4096).decode("utf-8", "replace"))

    def acquire(self) -> FolderLock:
        w = self.wording
        self.run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._read(fd) or {}
            os.close(fd)
            raise w.error(f"{self.run_dir} is in use by another {w.user} (pid {holder.get('pid', '?')} on "
                          f"host {holder.get('host', '?')}, since {holder.get('started', '?')}); wait for it to "
                          f"finish or use another {w.flag}") from None
        previous = self._read(fd)
        host = socket.gethostname()
        if previous and previous.get("host") == host and isinstance(previous.get("pid"), int) \
                and previous["pid"] != os.getpid() and pid_alive(previous["pid"]):
            # flock granted although the recorded holder still runs here: a filesystem without flock semantics
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            raise w.error(f"{self.run_dir} is in use by another {w.user} (pid {previous['pid']} on host "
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


class FolderLease:
    """``folder/.lease`` on an fsspec URL; the same interface as ``FolderLock`` (+ a real ``heartbeat``)."""

    def __init__(self, folder: str | Location, wording: Wording = OUTPUT,
                 timeout_s: float = LEASE_TIMEOUT_S) -> None:
        if not timeout_s > 0:
            raise ValueError(f"lease_timeout_s: expected a number of seconds > 0, got {timeout_s!r}")
        self.run_dir = Location(folder)
        self.path = self.run_dir / LEASE_NAME
        self.wording, self.timeout_s = wording, timeout_s
        self.record: dict | None = None
        self.stale_holder: dict | None = None  # the stale holder taken over, if any
        self._last_beat = 0.0

    @property
    def held(self) -> bool:
        return self.record is not None

    def _read(self) -> dict | None:
        try:
            raw = self.path.read_text()
        except FileNotFoundError:
            return None
        return _parse_holder(raw)

    def _in_use(self, holder: dict, why: str) -> str:
        w = self.wording
        return (f"{self.run_dir} is in use by another {w.user} (pid {holder.get('pid', '?')} on host "
                f"{holder.get('host', '?')}, since {holder.get('started', '?')}, {why}); wait for it to finish "
                f"or use another {w.flag}")

    def _fresh(self, holder: dict, now: float) -> str | None:
        """Why ``holder`` still holds the lease (one phrase), or None if it is stale."""
        beat = holder.get("heartbeat")
        if not isinstance(beat, (int, float)):
            return None  # not a lease this stack wrote (or damaged): nobody can be refreshing it
        pid = holder.get("pid")
        if holder.get("host") == socket.gethostname() and isinstance(pid, int) and pid != os.getpid() \
                and not pid_alive(pid):
            return None
        age = now - beat
        if age >= self.timeout_s:
            return None
        return f"last heartbeat {max(age, 0):.0f} s ago, stale after {_seconds(self.timeout_s)} s"

    def acquire(self) -> FolderLease:
        now = time.time()
        previous = self._read()
        if previous is not None:
            why = self._fresh(previous, now)
            if why is not None:
                raise self.wording.error(self._in_use(previous, why))
        self.stale_holder = previous
        record = {"host": socket.gethostname(), "pid": os.getpid(), "started": _stamp(now),
                  "token": uuid.uuid4().hex, "heartbeat": now, "heartbeat_at": _stamp(now)}
        self.path.write_text(json.dumps(record) + "\n")
        self._check_ours(record, "right after writing it")
        self.record, self._last_beat = record, now
        return self

    def _check_ours(self, record: dict, when: str) -> None:
        current = self._read()
        if current is None or current.get("token") != record["token"]:
            holder, w = current or {}, self.wording
            raise w.error(f"{self.run_dir}: lost the {w.lease} {when} to pid {holder.get('pid', '?')} on host "
                          f"{holder.get('host', '?')} (two runs started together, or this run was taken for "
                          f"dead); stopping this run -- use another {w.flag}")

    def heartbeat(self, force: bool = False) -> None:
        """Refresh the heartbeat (``force``: now; else at most every ``HEARTBEAT_EVERY_S``); raises if taken over."""
        if self.record is None:
            return
        now = time.time()
        if not force and now - self._last_beat < HEARTBEAT_EVERY_S:
            return
        self._check_ours(self.record, "while running")
        self.record = {**self.record, "heartbeat": now, "heartbeat_at": _stamp(now)}
        self.path.write_text(json.dumps(self.record) + "\n")
        self._last_beat = now

    def takeover_message(self) -> str:
        holder = self.stale_holder or {}
        beat = holder.get("heartbeat")
        age = f"last heartbeat {time.time() - beat:.0f} s ago" if isinstance(beat, (int, float)) else "no heartbeat"
        return (f"{self.path}: took over the stale lease of pid {holder.get('pid')} on host {holder.get('host')} "
                f"({age}; stale after {_seconds(self.timeout_s)} s, or its pid no longer runs on this host)")

    def release(self) -> None:
        record, self.record = self.record, None
        if record is None:
            return
        current = self._read()
        if current is not None and current.get("token") == record["token"]:  # never delete a successor's lease
            self.path.rm(ignore_errors=True)


#: local output folders this process holds now: resolved path -> [lock, depth] (``hold_output_folder`` nests)
_HELD: dict[str, list] = {}


@contextlib.contextmanager
def hold_output_folder(path: str | Path) -> Iterator[FolderLock]:
    """Hold the lock of the local output folder ``path`` (created if missing) while the block writes it.

    A second writer (another process) is refused with ``FolderInUseError`` naming the holder's host
    and pid; the stale lock of a dead writer is taken over silently (nothing of it is running). Nested
    holds of one folder in one process share the first lock."""
    if Location(str(path)).local is None:
        raise ValueError(f"out: expected a local folder (evaluation writes local files only), got {str(path)!r}")
    folder = Path(path)
    key = str(folder.resolve())
    entry = _HELD.get(key)
    if entry is None:
        entry = _HELD[key] = [FolderLock(folder, OUTPUT), 0]
        try:
            entry[0].acquire()
        except BaseException:
            del _HELD[key]
            raise
    entry[1] += 1
    try:
        yield entry[0]
    finally:
        entry[1] -= 1
        if entry[1] == 0:
            del _HELD[key]
            entry[0].release()
