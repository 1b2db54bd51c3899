"""``scores.jsonl``: per-step completion scores of any method, one JSON object per (method, episode).

Why a file format: E1 needs only each method's per-step score stream, the episode's task and
its t*, so a detector this stack did not train can be evaluated from a file, and the expensive
policy scoring is done once and reused by calibration (dev) and evaluation (test).

Line format: ``{"method": str, "episode": str, "task": "group:target", "t_star": int|null,
"scores": [s_0, ..., s_{T-1}]}``. The reader checks every line and stops at the first problem
with one error that names ``file:line``, what was found and what was expected.

Choices where the issue is silent (written down here):
- ``group`` must be one of the paper's four (craft/combat/mine/smelt): a typo would otherwise
  silently become a fifth group of Table 1. Extra keys on a line are allowed and ignored.
- Blank lines are skipped; a line without its newline at the end of the file (a killed append)
  is still parsed, and is reported as bad JSON if it is cut (``util.io.read_json_lines``: a score
  file is not resumed, so a torn last line is an error, not dropped).
- ``write_scores`` replaces a whole file atomically; ``append_scores`` adds lines with one write
  per call and an fsync, so a killed writer leaves at most one cut last line.
- ``stream_sha256``: the identity of one method's score stream, recorded in ``calibration.json``
  (issue 20). It hashes the canonical JSON of the records sorted by episode (sorted keys, no
  spaces, floats as Python writes them), so it depends on what was scored, not on the file's line
  order, spacing or the other methods in it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prismatic_cab.eval.core.metrics import GROUPS
from prismatic_cab.util.io import append_text, atomic_write_text, read_json_lines

FIELDS = ("method", "episode", "task", "t_star", "scores")


class ScoreFileError(ValueError):
    """A line of a score file that does not follow the format."""


@dataclass(frozen=True)
class ScoreRecord:
    """One method's per-step scores on one episode."""

    method: str
    episode: str
    task: str
    t_star: int | None
    scores: np.ndarray  # (T,) float64

    def to_json(self) -> dict:
        return {"method": self.method, "episode": self.episode, "task": self.task, "t_star": self.t_star,
                "scores": np.asarray(self.scores, dtype=np.float64).tolist()}


def _line(record: ScoreRecord) -> str:
    return json.dumps(record.to_json(), allow_nan=False, separators=(",", ":")) + "\n"


def write_scores(path: str | Path, records: Iterable[ScoreRecord]) -> Path:
    """Write a whole score file atomically (old content or new content, never half)."""
    return atomic_write_text(path, "".join(_line(r) for r in records))


def append_scores(path: str | Path, records: Iterable[ScoreRecord]) -> Path:
    """Append records to a score file (created if missing), one write + fsync per call."""
    return append_text(path, "".join(_line(r) for r in records))


def _fail(where: str, what: str) -> None:
    raise ScoreFileError(f"{where}: {what}")


def parse_record(obj: object, where: str) -> ScoreRecord:
    """Validate one decoded line; ``where`` is ``file:line`` for the error."""
    if not isinstance(obj, dict):
        _fail(where, f"expected a JSON object with fields {list(FIELDS)}, got {type(obj).__name__}")
    missing = [k for k in FIELDS if k not in obj]
    if missing:
        _fail(where, f"missing field(s) {missing}; expected {list(FIELDS)}")
    for key in ("method", "episode", "task"):
        if not isinstance(obj[key], str) or not obj[key]:
            _fail(where, f"field {key!r} must be a non-empty string, got {obj[key]!r}")
    group, sep, target = obj["task"].partition(":")
    if not sep or not target or group not in GROUPS:
        _fail(where, f"field 'task' is {obj['task']!r}; expected 'group:target' with group in {list(GROUPS)}")
    scores = obj["scores"]
    if not isinstance(scores, list) or not scores:
        _fail(where, "field 'scores' must be a non-empty list of numbers (one per step)")
    values = np.asarray(scores, dtype=np.float64) if all(type(s) in (int, float) for s in scores) else None
    if values is None or not np.isfinite(values).all():
        for i, s in enumerate(scores):  # slow path only to name the first bad entry
            if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s):
                _fail(where, f"field 'scores'[{i}] is {s!r}; expected a finite number")
    t_star = obj["t_star"]
    if t_star is not None:
        if isinstance(t_star, bool) or not isinstance(t_star, int):
            _fail(where, f"field 't_star' is {t_star!r}; expected an integer step or null")
        if not 0 <= t_star < len(scores):
            _fail(where, f"field 't_star' is {t_star}; expected a step in [0, {len(scores)}) (the episode's "
                         f"{len(scores)} scores) or null")
    return ScoreRecord(obj["method"], obj["episode"], obj["task"], t_star, values)


def read_scores(path: str | Path) -> list[ScoreRecord]:
    """All records of a score file, validated line by line (first problem -> ScoreFileError)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: score file not found")
    records: list[ScoreRecord] = []
    seen: dict[tuple[str, str], int] = {}
    try:
        lines = read_json_lines(path, resumable=False)
    except ValueError as e:   # a line that is not JSON, named file:line
        raise ScoreFileError(str(e)) from None
    for line in lines:
        where = f"{path}:{line.number}"
        rec = parse_record(line.value, where)
        key = (rec.method, rec.episode)
        if key in seen:
            _fail(where, f"duplicate (method, episode) = {key}, first given on line {seen[key]}")
        seen[key] = line.number
        records.append(rec)
    return records


def stream_sha256(records: Iterable[ScoreRecord]) -> str:
    """sha256 of the canonical JSON of ``records`` (one method's) sorted by episode (module docstring)."""
    canonical = [r.to_json() for r in sorted(records, key=lambda r: r.episode)]
    text = json.dumps(canonical, allow_nan=False, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def group_by_method(records: Sequence[ScoreRecord]) -> dict[str, list[ScoreRecord]]:
    """Records per method, methods in order of first appearance, episodes in file order."""
    out: dict[str, list[ScoreRecord]] = {}
    for r in records:
        out.setdefault(r.method, []).append(r)
    return out
