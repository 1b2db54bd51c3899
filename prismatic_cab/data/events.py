"""First-success events: t* = the first jsonl line whose counter exceeds its value at the episode start.

Counters are cumulative per world, so they may be non-zero on line 0; "first" is relative to the
episode's first line. With stitching, consecutive segments of one session (same
``<alias>-<session-id>`` prefix) form one episode: the baseline is the session's first line and
an event is reported once, in the segment where it happens, as a line index of that segment.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Event:
    recording: str   # path relative to the input folder, without suffix
    task: str        # task id "group:target"
    t_star: int      # 0-based jsonl line index in ``recording``


@dataclass(frozen=True)
class CounterTrack:
    """A cumulative counter of one recording, kept as its first value and its change points."""

    first: int
    changes: tuple[tuple[int, int], ...]  # (line, new value) wherever the value changes

    @classmethod
    def from_series(cls, series: np.ndarray) -> CounterTrack:
        series = np.asarray(series, dtype=np.int64)
        idx = np.flatnonzero(np.diff(series)) + 1
        return cls(int(series[0]), tuple((int(i), int(series[i])) for i in idx))

    def first_above(self, baseline: int) -> int | None:
        if self.first > baseline:
            return 0
        return next((line for line, value in self.changes if value > baseline), None)


_SESSION = re.compile(r"^(?P<session>.+)-(?P<date>\d{8})-(?P<time>\d{6})$")


def session_of(recording: str) -> tuple[str, str] | None:
    """(session key, sortable timestamp) of a VPT recording name ``.../<alias>-<session>-<date>-<HHMMSS>``."""
    head, _, name = recording.rpartition("/")
    m = _SESSION.match(name)
    if m is None:
        return None
    return f"{head}/{m['session']}", m["date"] + m["time"]


def resolve_events(tracks: dict[str, dict[str, CounterTrack]], stitch: bool = False) -> list[Event]:
    """Events for ``tracks[recording][task]``; sorted by (recording, task)."""
    episodes: dict[str, list[tuple[str, str]]] = {}
    for rec in tracks:
        key = session_of(rec) if stitch else None
        episodes.setdefault(key[0] if key else rec, []).append((key[1] if key else "", rec))
    events = []
    for members in episodes.values():
        ordered = [rec for _, rec in sorted(members)]
        for task in sorted({t for rec in ordered for t in tracks[rec]}):
            baseline = tracks[ordered[0]][task].first
            for rec in ordered:
                t_star = tracks[rec][task].first_above(baseline)
                if t_star is not None:
                    events.append(Event(rec, task, t_star))
                    break
    return sorted(events, key=lambda e: (e.recording, e.task))
