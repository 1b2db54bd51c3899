"""E1's typed results: a method's identity (``MethodId``) and the layout of ``results.json`` (``E1Results``).

Why types: the E1 writer (``e1.evaluate_e1``), its table (``e1.e1_table``) and every reader (the study's
report, selection and learn verdict) used to index the same nested dict by string keys, so a renamed key
broke nothing until the smoke study. Here the layout is defined once; ``to_json`` writes exactly the keys
(and order) ``results.json`` always had, ``from_json`` refuses a file that lacks one, naming
``file: methods.<m>.test.<field>``. Values are kept as written (ints stay ints, undefined values None).

A method's name is ``NAME/readout`` for a BPT export's readouts (``cab/full``) and the bare name
otherwise (``binary``, a detector's own name, ``cab/full/shuffled``): ``MethodId.parse`` splits a
trailing BPT readout off and ``str()`` joins it back, so ``str(MethodId.parse(n)) == n`` for every name.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.eval.core.switching import BPT_READOUTS, SwitchRule

SHUFFLED = "shuffled"   # the study's control: a method's scores permuted across episodes (``<method>/shuffled``)
CONSTANT_CONTROL = "control/constant"   # the study's control that fires at every step (constant score 1)


def is_control(method: str) -> bool:
    """Is ``method`` one of the study's controls (the constant score, or a method's shuffled scores)?"""
    return method == CONSTANT_CONTROL or method.endswith(f"/{SHUFFLED}")


@dataclass(frozen=True)
class MethodId:
    """A method's identity: the export or detector (``name``) and the BPT readout of its row (None: no readout)."""

    name: str
    readout: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"MethodId.name must be a non-empty string, got {self.name!r}")
        if self.readout is not None and self.readout not in BPT_READOUTS:
            raise ValueError(f"MethodId.readout must be one of {list(BPT_READOUTS)} or None, got {self.readout!r}")
        head, sep, last = self.name.rpartition("/")
        if self.readout is None and sep and head and last in BPT_READOUTS:   # one form per name: equal iff same str
            object.__setattr__(self, "name", head)
            object.__setattr__(self, "readout", last)

    @classmethod
    def parse(cls, text: object, where: str = "method") -> MethodId:
        """``"cab/full"`` -> (cab, full); a name without a trailing BPT readout is its own ``name``."""
        if not isinstance(text, str) or not text:
            raise ValueError(f"{where}: a method name must be a non-empty string, got {text!r}")
        if text.startswith("/") and text[1:] in BPT_READOUTS:
            raise ValueError(f"{where}: method name {text!r} has a readout but no name before it "
                             f"(expected NAME/readout, e.g. 'cab/full')")
        return cls(text)

    def __str__(self) -> str:
        return self.name if self.readout is None else f"{self.name}/{self.readout}"

    def shuffled(self) -> str:
        """The name of this method's shuffled-scores control row."""
        return f"{self}/{SHUFFLED}"


def require_fields(d: object, names: tuple[str, ...], where: str, error: type[Exception] = ValueError) -> dict:
    """``d`` as a dict holding every field of ``names`` (extra fields are ignored), else one ``error`` naming it.
    The one missing-field check of every typed JSON layout (E1 results, E2 results, the study's stage summaries)."""
    if not isinstance(d, dict):
        raise error(f"{where}: expected a JSON object, got {type(d).__name__}")
    missing = [k for k in names if k not in d]
    if missing:
        raise error(f"{where}: missing field {missing[0]!r} (expected {list(names)})")
    return d


@dataclass(frozen=True)
class OneShotMetrics:
    """The one-shot E1 of a rule (the first trigger decides): counts and rates."""

    tp: int
    fn: int
    fp: int
    tn: int
    premature: int
    late: int
    precision: float | None
    recall: float | None
    f1: float | None

    FIELDS = ("tp", "fn", "fp", "tn", "premature", "late", "precision", "recall", "f1")

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.FIELDS}

    @classmethod
    def from_json(cls, d: object, where: str) -> OneShotMetrics:
        d = require_fields(d, cls.FIELDS, where)
        return cls(*(d[k] for k in cls.FIELDS))


@dataclass(frozen=True)
class TestMetrics:
    """A frozen rule's E1 on the test bank, its one-shot E1 and the raw score's step ranking."""

    tp: int
    fn: int
    fp: int
    tn: int
    precision: float | None
    recall: float | None
    f1: float | None
    false_completion: float | None
    group_f1: dict[str, float | None]
    r_worst: float | None
    oneshot: OneShotMetrics
    step_auroc: float | None
    step_ap: float | None
    step_base_rate: float

    FIELDS = ("tp", "fn", "fp", "tn", "precision", "recall", "f1", "false_completion", "group_f1", "r_worst",
              "oneshot", "step_auroc", "step_ap", "step_base_rate")

    @property
    def n_events(self) -> int:
        return self.tp + self.fn

    def value(self, metric: str) -> float | None:
        """A scalar metric by name (``f1``, ``false_completion``, ``r_worst``, ``step_ap``, ...)."""
        if metric not in self.FIELDS or metric in ("group_f1", "oneshot"):
            raise KeyError(f"E1 test metrics have no scalar {metric!r} (fields: {list(self.FIELDS)})")
        return getattr(self, metric)

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in self.FIELDS}
        out["group_f1"], out["oneshot"] = dict(self.group_f1), self.oneshot.to_json()
        return out

    @classmethod
    def from_json(cls, d: object, where: str) -> TestMetrics:
        d = require_fields(d, cls.FIELDS, where)
        values = {k: d[k] for k in cls.FIELDS}
        values["group_f1"] = dict(require_fields(d["group_f1"], (), f"{where}.group_f1"))
        values["oneshot"] = OneShotMetrics.from_json(d["oneshot"], f"{where}.oneshot")
        return cls(**values)


@dataclass(frozen=True)
class MethodResult:
    """One method's row of ``results.json``: its frozen rule, its dev metrics, test metrics and 95% CIs."""

    calibration: SwitchRule
    dev: dict
    test: TestMetrics
    ci: dict   # metric -> [lo, hi]; "group_f1" -> {group: [lo, hi]}

    FIELDS = ("calibration", "dev", "test", "ci")

    def ci_of(self, metric: str) -> list | None:
        """The [lo, hi] of ``metric`` (None where it has no CI)."""
        return self.ci.get(metric)

    def to_json(self) -> dict:
        return {"calibration": self.calibration.to_json(), "dev": self.dev, "test": self.test.to_json(),
                "ci": self.ci}

    @classmethod
    def from_json(cls, d: object, where: str) -> MethodResult:
        d = require_fields(d, cls.FIELDS, where)
        return cls(SwitchRule.from_json(d["calibration"], f"{where}.calibration"),
                   require_fields(d["dev"], (), f"{where}.dev"), TestMetrics.from_json(d["test"], f"{where}.test"),
                   require_fields(d["ci"], (), f"{where}.ci"))


@dataclass(frozen=True)
class E1Results:
    """``results.json`` of one E1 evaluation (layout: ``e1`` module docstring)."""

    delta: int
    n_bootstrap: int
    seed: int
    n_episodes: int
    n_events: int
    always_fire_f1: float
    calibrated_by: str
    groups: list[str]
    reference: str | None
    calibration_file: str | None
    methods: dict[str, MethodResult]
    paired: dict[str, dict]   # "ref - m" -> metric -> {"diff", "ci"}

    FIELDS = ("delta", "n_bootstrap", "seed", "n_episodes", "n_events", "always_fire_f1", "calibrated_by", "groups",
              "reference", "calibration_file", "methods", "paired")

    def row(self, method: MethodId | str) -> MethodResult:
        """The row of ``method``; a missing row names the rows there are."""
        key = str(method)
        if key not in self.methods:
            raise KeyError(f"E1 results have no row for method {key!r} (rows: {sorted(self.methods)})")
        return self.methods[key]

    def paired_of(self, other: MethodId | str) -> dict:
        """The paired differences reference minus ``other``."""
        key = f"{self.reference} - {other}"
        if key not in self.paired:
            raise KeyError(f"E1 results have no paired difference {key!r} (have: {sorted(self.paired)})")
        return self.paired[key]

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in self.FIELDS}
        out["methods"] = {m: r.to_json() for m, r in self.methods.items()}
        return out

    @classmethod
    def from_json(cls, d: object, where: str) -> E1Results:
        d = require_fields(d, cls.FIELDS, where)
        values = {k: d[k] for k in cls.FIELDS}
        methods = require_fields(d["methods"], (), f"{where}: methods")
        values["methods"] = {m: MethodResult.from_json(r, f"{where}: methods.{m}") for m, r in methods.items()}
        values["paired"] = require_fields(d["paired"], (), f"{where}: paired")
        return cls(**values)

    @classmethod
    def load(cls, path: str | Path) -> E1Results:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing (did its E1 run finish?)")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not valid JSON ({err})") from None
        return cls.from_json(data, str(path))


def as_results(results: E1Results | Mapping) -> E1Results:
    """``results`` typed (a dict of ``E1Results.to_json()``'s layout is read, and checked, as one)."""
    return results if isinstance(results, E1Results) else E1Results.from_json(dict(results), "E1 results")
