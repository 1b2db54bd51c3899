"""Typed summaries of the study's bank, Single-SR and audit stages (what their ``.done`` markers hold).

Why: the report read these three summaries by string key (``b["event_rate_per_group"]``, ``summary.get("cases")``),
so a renamed key in a stage broke nothing until the report came out wrong. Each type here is written by its stage
(``to_json``: the keys and order the markers always had) and read by the report (``from_json``: a missing field is
one error naming the stage and the field).
"""

from __future__ import annotations

from dataclasses import dataclass

from prismatic_cab.eval.core.results import require_fields
from prismatic_cab.study.runner import StageError


@dataclass(frozen=True)
class GroupEventRate:
    """Episodes with an event among a group's episodes of one bank."""

    episodes: int
    events: int
    event_rate: float | None

    FIELDS = ("episodes", "events", "event_rate")

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.FIELDS}

    @classmethod
    def from_json(cls, d: object, where: str) -> GroupEventRate:
        d = require_fields(d, cls.FIELDS, where, StageError)
        return cls(*(d[k] for k in cls.FIELDS))


@dataclass(frozen=True)
class BankSplit:
    """One bank of the banks stage: its episode count and event rate per task group."""

    episodes: int
    event_rate_per_group: dict[str, GroupEventRate]

    def to_json(self) -> dict:
        return {"episodes": self.episodes,
                "event_rate_per_group": {g: r.to_json() for g, r in self.event_rate_per_group.items()}}

    @classmethod
    def from_json(cls, d: object, where: str) -> BankSplit:
        d = require_fields(d, ("episodes", "event_rate_per_group"), where, StageError)
        return cls(d["episodes"], {g: GroupEventRate.from_json(r, f"{where}.event_rate_per_group.{g}")
                                   for g, r in d["event_rate_per_group"].items()})


def banks_from_json(d: object, where: str) -> dict[str, BankSplit]:
    """The banks stage's summary: split -> ``BankSplit``, in the order written (dev, then test)."""
    if not isinstance(d, dict):
        raise StageError(f"{where}: expected an object of splits, got {type(d).__name__}")
    return {split: BankSplit.from_json(b, f"{where}.{split}") for split, b in d.items()}


@dataclass(frozen=True)
class SingleSRSummary:
    """The e2_single stage: how many single tasks, the episodes run, and the E2 speed line."""

    tasks: int
    episodes: object
    speed: object

    def to_json(self) -> dict:
        return {"tasks": self.tasks, "episodes": self.episodes, "speed": self.speed}

    @classmethod
    def from_json(cls, d: object, where: str) -> SingleSRSummary:
        d = require_fields(d, ("tasks", "episodes", "speed"), where, StageError)
        return cls(d["tasks"], d["episodes"], d["speed"])


@dataclass(frozen=True)
class AuditSummary:
    """The audit stage: its plots, the test episode picked per case (None: no such episode), reliability, ECE."""

    plots: object
    cases: dict[str, str | None]
    reliability: str
    ece: object

    def to_json(self) -> dict:
        return {"plots": self.plots, "cases": self.cases, "reliability": self.reliability, "ece": self.ece}

    @classmethod
    def from_json(cls, d: object, where: str) -> AuditSummary:
        d = require_fields(d, ("plots", "cases", "reliability", "ece"), where, StageError)
        return cls(d["plots"], d["cases"], d["reliability"], d["ece"])
