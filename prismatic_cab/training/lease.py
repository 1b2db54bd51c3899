"""The run-dir lock of a run dir on an object store (an fsspec URL): a lease record with a heartbeat.

Why: ``fcntl.flock`` (``run_dir.py``) needs a filesystem; S3/GCS have no locks and no process
that could release one when a run dies. Rank 0 writes ``run_dir/.lease`` -- host, pid, start
time, a random token and a heartbeat time -- and refreshes the heartbeat on log and checkpoint
steps (at most every ``HEARTBEAT_EVERY_S`` seconds between checkpoints; host I/O only, never a
device sync). A second run is refused while the heartbeat is younger than ``LEASE_TIMEOUT_S``
(15 minutes: longer than any gap between log steps or any checkpoint save this stack expects; a
run whose log steps or saves are further apart must log more often). An older lease, or one of
a pid that no longer runs on this same host, is stale: taken over with a warning. A clean end
deletes the lease.

What this cannot do: an object store has no compare-and-swap here, so two runs starting within
the same second may both read "no lease" and both write one. Each re-reads its record right
after writing it, and every heartbeat checks that the lease still carries its own token: the
run that lost stops with one ``RunDirError`` line naming the holder, at its next log step at
the latest. Clocks of different hosts are compared, so their skew must stay well below the
timeout (NTP gives milliseconds).
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid

from prismatic_cab.training.location import Location
from prismatic_cab.training.run_dir import LEASE_NAME, RunDirError, pid_alive

#: a lease whose heartbeat is older than this (seconds) belongs to a run that is gone
LEASE_TIMEOUT_S = 15 * 60
#: between checkpoint steps, the heartbeat is written at most this often (seconds)
HEARTBEAT_EVERY_S = 60


def _stamp(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(t))


class RunDirLease:
    """``run_dir/.lease`` on an fsspec URL; the same interface as ``run_dir.RunDirLock`` (+ ``heartbeat``)."""

    def __init__(self, run_dir: str | Location) -> None:
        self.run_dir = Location(run_dir)
        self.path = self.run_dir / LEASE_NAME
        self.record: dict | None = None
        self.stale_holder: dict | None = None  # the stale holder taken over, if any
        self._last_beat = 0.0

    @property
    def held(self) -> bool:
        return self.record is not None

    def _read(self) -> dict | None:
        try:
            raw = self.path.read_text().strip()
        except FileNotFoundError:
            return None
        if not raw:
            return None
        try:
            holder = json.loads(raw)
        except ValueError:
            return {"host": "?", "pid": "?", "raw": raw[:80]}
        return holder if isinstance(holder, dict) else {"host": "?", "pid": "?", "raw": raw[:80]}

    def _in_use(self, holder: dict, why: str) -> str:
        return (f"{self.run_dir} is in use by another training run (pid {holder.get('pid', '?')} on host "
                f"{holder.get('host', '?')}, since {holder.get('started', '?')}, {why}); wait for it to finish "
                f"or use another --run_dir")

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
        if age >= LEASE_TIMEOUT_S:
            return None
        return f"last heartbeat {max(age, 0):.0f} s ago, stale after {LEASE_TIMEOUT_S} s"

    def acquire(self) -> RunDirLease:
        now = time.time()
        previous = self._read()
        if previous is not None:
            why = self._fresh(previous, now)
            if why is not None:
                raise RunDirError(self._in_use(previous, why))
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
            holder = current or {}
            raise RunDirError(f"{self.run_dir}: lost the run-dir lease {when} to pid {holder.get('pid', '?')} on host "
                              f"{holder.get('host', '?')} (two runs started together, or this run was taken for "
                              f"dead); stopping this run -- use another --run_dir")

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
                f"({age}; stale after {LEASE_TIMEOUT_S} s, or its pid no longer runs on this host)")

    def release(self) -> None:
        record, self.record = self.record, None
        if record is None:
            return
        current = self._read()
        if current is not None and current.get("token") == record["token"]:  # never delete a successor's lease
            self.path.rm(ignore_errors=True)
