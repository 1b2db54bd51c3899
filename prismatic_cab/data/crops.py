"""Event-centred asymmetric crops: which lines of a recording a segment stores, and its decision steps.

Decision steps run from t* - pre_event to t* + K + post_buffer (far before, to learn anticipatory
evidence; shortly after, to learn confirmatory evidence). The stored segment adds F-1 context
frames before the first decision step and C-1 action steps after the last one, clipped to the
recording, so every example (segment, t) can be cut from it alone.

A negative segment (``crop.negatives_per_recording`` > 0, issue 18's flag) is a whole recording without the
event: every line is a decision step, and every label says "no event" (d = ``NO_EVENT``).
"""

from __future__ import annotations

from dataclasses import dataclass

from prismatic_cab.conf.data import CropConfig


@dataclass(frozen=True)
class Crop:
    start: int          # first stored line (inclusive)
    stop: int           # last stored line + 1
    decision_lo: int    # first decision step (line index, inclusive)
    decision_hi: int    # last decision step (line index, inclusive)


def event_crop(t_star: int, num_lines: int, cfg: CropConfig) -> Crop | None:
    """The crop around ``t_star`` in a recording of ``num_lines`` lines (None if nothing fits)."""
    lo = max(0, t_star - cfg.pre_event)
    hi = min(num_lines - 1, t_star + cfg.bpt_window + cfg.post_buffer)
    if hi < lo:
        return None
    start = max(0, lo - (cfg.context_frames - 1))
    stop = min(num_lines, hi + cfg.chunk_len)
    return Crop(start, stop, lo, hi)


def negative_crop(num_lines: int) -> Crop | None:
    """The whole recording as one segment of decision steps (a recording in which the event never happens)."""
    return Crop(0, num_lines, 0, num_lines - 1) if num_lines > 0 else None
