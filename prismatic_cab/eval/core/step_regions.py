"""Where a step ranking fails: the in-window steps against each kind of negative step, separately.

Why: the pooled step AUROC (``step_ranking``) mixes three kinds of negatives with different causes of error:
steps long before the event (the model fires early), steps after the window (it keeps firing once the event
is past: a post-event stretch the training crops never showed), and every step of an episode without the
event (it fires on activity that never completes). One AUROC per kind, and the mean score per region, say
which lever to pull. Regions use the E1 window |t - t*| <= Delta; AUROC counts ties one half (``util.ranking``).
``no_event_by_source`` splits the no-event steps once more, by where their episodes came from (a bank's behaviour
kind and task group): a pooled no-event AUROC hides that a detector fires on one behaviour only.
``late_by_distance`` splits the late steps by their distance t - t*: whether the ranking fails only past the end
of the training crops (t* + K + post_buffer) or everywhere after the window says which data lever can help.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from prismatic_cab.eval.core.metrics import DELTA, nan_to_none, window_bounds
from prismatic_cab.util.ranking import auroc

REGIONS = ("window", "early", "late", "no_event")
#: the right edges of the late steps' distance bins (t - t*): the study's crops end at t* + 30, post_buffer 60's at
#: t* + 80; the last bin takes every later step
LATE_EDGES = (80, 200, 400)


def step_regions(length: int, t_star: int | None, delta: int = DELTA) -> np.ndarray:
    """(length,) region index into ``REGIONS`` of every step of one episode."""
    region = np.full(int(length), REGIONS.index("no_event"), dtype=np.int64)
    if t_star is not None:
        lo, hi = window_bounds(int(t_star), int(length), delta)
        region[:lo] = REGIONS.index("early")
        region[lo:hi + 1] = REGIONS.index("window")
        region[hi + 1:] = REGIONS.index("late")
    return region


def region_summary(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], delta: int = DELTA) -> dict:
    """``{region: {"steps", "mean_score"}}`` and ``auroc_vs_<region>`` (window steps against that region's)."""
    if len(scores) != len(t_stars):
        raise ValueError(f"{len(scores)} score streams but {len(t_stars)} t* values")
    values = [np.asarray(s, dtype=np.float64).reshape(-1) for s in scores]
    value = np.concatenate(values) if values else np.zeros(0)
    region = np.concatenate([step_regions(v.size, t, delta) for v, t in zip(values, t_stars)]) if values \
        else np.zeros(0, dtype=np.int64)
    out: dict = {}
    window = value[region == 0]
    for k, name in enumerate(REGIONS):
        part = value[region == k]
        out[name] = {"steps": int(part.size), "mean_score": nan_to_none(float(part.mean()) if part.size else np.nan)}
        if name != "window":
            out[f"auroc_vs_{name}"] = window_auroc(window, part)
    return out


def _window_steps(values: Sequence[np.ndarray], t_stars: Sequence[int | None], delta: int) -> np.ndarray:
    """Every in-window step's score of every episode, concatenated (the positives each split ranks)."""
    parts = [v[step_regions(v.size, t, delta) == REGIONS.index("window")] for v, t in zip(values, t_stars)]
    return np.concatenate(parts) if parts else np.zeros(0)


def window_auroc(window: np.ndarray, negatives: np.ndarray) -> float | None:
    """AUROC of window steps against ``negatives`` (ties one half); None without both kinds of step."""
    if window.size == 0 or negatives.size == 0:
        return None
    both = np.concatenate([window, negatives])
    labels = np.concatenate([np.ones(window.size, bool), np.zeros(negatives.size, bool)])
    return nan_to_none(auroc(both, labels))


def no_event_by_source(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], sources: Sequence[str],
                       delta: int = DELTA) -> dict:
    """``{source: {"episodes", "steps", "mean_score", "auroc_vs_window"}}``: the window steps of every event episode
    ranked against the steps of each source's no-event episodes (``sources[i]`` names episode i's source)."""
    if not len(scores) == len(t_stars) == len(sources):
        raise ValueError(f"{len(scores)} score streams, {len(t_stars)} t* values and {len(sources)} sources")
    values = [np.asarray(s, dtype=np.float64).reshape(-1) for s in scores]
    window = _window_steps(values, t_stars, delta)
    out = {}
    for source in sorted({src for src, t in zip(sources, t_stars) if t is None}):
        part = [v for v, t, src in zip(values, t_stars, sources) if t is None and src == source]
        steps = np.concatenate(part)
        out[source] = {"episodes": len(part), "steps": int(steps.size), "mean_score": nan_to_none(float(steps.mean())),
                       "auroc_vs_window": window_auroc(window, steps)}
    return out


def late_by_distance(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], edges: Sequence[int] = LATE_EDGES,
                     delta: int = DELTA) -> dict:
    """``{"<lo>-<hi>": {"steps", "mean_score", "auroc_vs_window"}}``: all window steps against the late steps whose
    distance t - t* lies in (lo, hi] (bins from the window's end ``delta`` through ``edges``; the last is open)."""
    if len(scores) != len(t_stars):
        raise ValueError(f"{len(scores)} score streams but {len(t_stars)} t* values")
    if list(edges) != sorted(set(edges)) or (edges and edges[0] <= delta):
        raise ValueError(f"edges: expected increasing distances above the window's {delta}, got {list(edges)}")
    values = [np.asarray(s, dtype=np.float64).reshape(-1) for s in scores]
    window = _window_steps(values, t_stars, delta)
    late, distance = [], []
    for v, t in zip(values, t_stars):
        if t is not None:
            is_late = step_regions(v.size, t, delta) == REGIONS.index("late")
            late.append(v[is_late])
            distance.append(np.arange(v.size)[is_late] - int(t))
    late = np.concatenate(late) if late else np.zeros(0)
    distance = np.concatenate(distance) if distance else np.zeros(0, dtype=np.int64)
    bounds = [delta, *edges, None]
    out = {}
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        part = late[(distance > lo) & (distance <= hi if hi is not None else True)]
        out[f"{lo}-{hi if hi is not None else 'end'}"] = {
            "steps": int(part.size), "mean_score": nan_to_none(float(part.mean()) if part.size else np.nan),
            "auroc_vs_window": window_auroc(window, part)}
    return out
