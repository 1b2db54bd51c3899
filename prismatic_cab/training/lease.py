"""The run-dir lock of a run dir on an object store (an fsspec URL): a lease record with a heartbeat.

Why: ``fcntl.flock`` (``run_dir.py``) needs a filesystem; S3/GCS have no locks and no process
that could release one when a run dies. Rank 0 writes ``run_dir/.lease`` -- host, pid, start
time, a random token and a heartbeat time -- and refreshes the heartbeat on log and checkpoint
steps (at most every ``HEARTBEAT_EVERY_S`` seconds between checkpoints; host I/O only, never a
device sync). A second run is refused while the heartbeat is younger than ``--lease_timeout_s``
(default ``LEASE_TIMEOUT_S``, 15 minutes: longer than any gap between log steps or any checkpoint
save this stack expects; a run whose log steps or saves are further apart must log more often or
raise it). An older lease, or one of a pid that no longer runs on this same host, is stale: taken
over with a warning. A clean end deletes the lease.

The mechanism (and what it cannot do: no compare-and-swap on an object store; the loser of two
runs started in the same second stops at its next heartbeat) is ``util/folder_lock.FolderLease``,
shared with evaluation's output folders; this class only gives it a training name. It imports
nothing of ``run_dir.py``: ``run_dir.open_run_dir_lock`` makes it with training's wording.
"""

from __future__ import annotations

from prismatic_cab.util.folder_lock import HEARTBEAT_EVERY_S, LEASE_TIMEOUT_S, FolderLease, Wording
from prismatic_cab.util.location import Location

__all__ = ["HEARTBEAT_EVERY_S", "LEASE_TIMEOUT_S", "RunDirLease"]


class RunDirLease(FolderLease):
    """``run_dir/.lease`` on an fsspec URL; the same interface as ``run_dir.RunDirLock`` (+ ``heartbeat``)."""

    def __init__(self, run_dir: str | Location, wording: Wording, timeout_s: float = LEASE_TIMEOUT_S) -> None:
        super().__init__(run_dir, wording, timeout_s)
