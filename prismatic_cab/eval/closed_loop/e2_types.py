"""E2's typed records: an episode's key, a line of ``episodes.jsonl`` and an entry of E2's ``results.json``.

Why types: the runner wrote keys ``name|mode|tasks|i`` and split them back on ``|``; the report read
E2's entries key by key. Each shape is defined here once, beside the code that writes it:

- ``EpisodeKey``: which episode a record is (export, switching mode, task tuple, index within the task);
  ``str()`` is the ``name|mode|a+b|0007`` key of the file, ``parse`` its inverse.
- ``E2Record``: one line of ``episodes.jsonl`` / ``reference.jsonl``. A ``TypedDict``, because the
  records are handed on as the dicts the CLI and the metrics read; ``record_from_json`` checks a line
  read back (``RECORD_FIELDS``), ``record_to_json`` writes one (key order as written since E2 began).
- ``E2Entry`` / ``E2Results``: the summary of one (export, switching) run and E2's ``results.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

from prismatic_cab.eval.core.metrics import E2_METRICS
from prismatic_cab.eval.core.results import require_fields

#: fields every record line must have
RECORD_FIELDS = ("key", "export", "switching", "tasks", "seed", "first_success", "settings")


@dataclass(frozen=True)
class EpisodeKey:
    """Which E2 episode a record is: export name, switching mode (``fs``, ``cd``, ``reference``), tasks, index."""

    export: str
    mode: str
    tasks: tuple[str, ...]
    index: int

    def __str__(self) -> str:
        return f"{self.export}|{self.mode}|{'+'.join(self.tasks)}|{self.index:04d}"

    @classmethod
    def parse(cls, text: str, where: str = "episode key") -> EpisodeKey:
        parts = text.split("|") if isinstance(text, str) else []
        if len(parts) != 4 or not all(parts) or not parts[3].isdigit():
            raise ValueError(f"{where}: {text!r} is not an E2 episode key (expected 'export|mode|tasks|index', "
                             f"e.g. 'cab|cd|mine:oak_log+craft:crafting_table|0003')")
        return cls(parts[0], parts[1], tuple(parts[2].split("+")), int(parts[3]))

    def video_name(self) -> str:
        """The recording's file stem (no ``|`` or ``:`` in file names)."""
        return str(self).replace("|", "_").replace(":", "-")


class E2Record(TypedDict):
    """One finished episode (or switching-OFF reference); ``seed`` is the episode's, ``settings["seed"]`` the run's."""

    key: str
    export: str
    export_sha256: str
    switching: str
    how_on: bool
    control: str
    tasks: list[str]
    seed: int
    first_success: list[int | None]
    switch_step: int | None
    success: list[bool]
    length: int
    settings: dict


def record_to_json(record: E2Record) -> str:
    """The record's line of ``episodes.jsonl`` (with its newline)."""
    return json.dumps(record) + "\n"


def record_from_json(obj: object, where: str) -> E2Record:
    """A decoded line as a record; a line without every ``RECORD_FIELDS`` field is refused naming ``where``."""
    missing = [k for k in RECORD_FIELDS if not isinstance(obj, dict) or k not in obj]
    if missing:
        raise ValueError(f"{where}: not an E2 record (no {missing[0]!r} field; expected one JSON object "
                         f"per line with {list(RECORD_FIELDS)}, as this evaluation writes them)")
    return obj


@dataclass(frozen=True)
class E2Entry:
    """Rates, counts and 95% CIs of one (export, switching) run (``e2_metrics`` docstring)."""

    export: str
    switching: str
    how: bool | None
    rates: dict[str, float | None]   # E2_METRICS -> value
    n_episodes: int
    n_single: int
    n_composite: int
    n_first_done: int
    n_timed: int
    ci: dict[str, list]              # E2_METRICS -> [lo, hi]

    COUNTS = ("n_episodes", "n_single", "n_composite", "n_first_done", "n_timed")

    def cell(self, metric: str) -> tuple[float | None, list | None]:
        """(value, [lo, hi]) of ``metric``."""
        if metric not in E2_METRICS:
            raise KeyError(f"E2 entries have no metric {metric!r} (metrics: {list(E2_METRICS)})")
        return self.rates[metric], self.ci.get(metric)

    def to_json(self) -> dict:
        return {"export": self.export, "switching": self.switching, "how": self.how, **self.rates,
                **{k: getattr(self, k) for k in self.COUNTS}, "ci": self.ci}

    @classmethod
    def from_json(cls, d: object, where: str) -> E2Entry:
        fields = ("export", "switching", "how", *E2_METRICS, *cls.COUNTS, "ci")
        d = require_fields(d, fields, where)
        return cls(d["export"], d["switching"], d["how"], {m: d[m] for m in E2_METRICS},
                   *(d[k] for k in cls.COUNTS), d["ci"])


@dataclass(frozen=True)
class E2Results:
    """E2's ``results.json``: ``{"entries": [...]}``."""

    entries: list[E2Entry]

    def entry(self, export: str, switching: str) -> E2Entry | None:
        """The first entry of (export, switching), None if the run has none."""
        return next((e for e in self.entries if e.export == export and e.switching == switching), None)

    def to_json(self) -> dict:
        return {"entries": [e.to_json() for e in self.entries]}

    @classmethod
    def from_json(cls, d: object, where: str) -> E2Results:
        if not isinstance(d, dict) or not isinstance(d.get("entries"), list):
            raise ValueError(f"{where}: missing field 'entries' (a list of E2 entries)")
        return cls([E2Entry.from_json(e, f"{where}: entries[{i}]") for i, e in enumerate(d["entries"])])

    @classmethod
    def load(cls, path: str | Path) -> E2Results:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not valid JSON ({err})") from None
        return cls.from_json(data, str(path))
