"""The frozen ``calibration.json``: its rules, where they came from, and every check a reader makes.

Why a module of its own: the search (``calibration.py``) is pure numpy over score streams; this file is the
format and its refusals, read by E1, E2, audit and the study alike.

Provenance (version 3, issue 20). Why: a rule fitted on the *test* scores was accepted for test (F1
0.667 -> 0.933 on the demo), a calibration of another export with the same name and K was accepted
by E1, E2 and audit, and a hand-edited ``rule.kernel`` or ``L = 10000`` was loaded. So the file
records where its rules came from, and every reader checks what it can:

- ``L_grid``: the grid searched. ``provenance``: ``{"dev_source", "dev_episodes"}``, the dev bank's
  (or dev score file's) path -- null for records handed over in memory -- and the sorted ids of the
  dev episodes the rules were fitted on. Per method ``provenance``: ``{"scores_sha256", "export",
  "weights_sha256"}``: the sha256 of the method's dev score stream (``scores_io.stream_sha256``: the
  canonical JSON of its dev records sorted by episode), and, for rules from exports
  (``e1_exports.score_exports``), the export's folder and its weights sha256 (its manifest's,
  verified at load); both null for a score file's method.
- Every load checks each rule against itself: its ``kernel`` is the entry's ``readout`` (BPT heads)
  or, where the entry has no readout, its ``head`` (baselines, external scores); 1 <= L <= the
  largest L of ``L_grid`` (2 * delta, the largest any grid may hold, for files older than version
  3); theta finite and H >= 0. A failure is one line naming ``file: methods.<m>.rule.<field>``.
- ``check_test_episodes``: a test split that shares an episode id with ``dev_episodes`` is
  refused naming both files and an example id. ``check_weights`` (``rule_for(..., weights=...)``,
  called by E1 with exports, E2's CD and audit): a rule calibrated on other weights (or on a score
  file, whose weights are unknown) is refused naming the file and the export.
- Older files. Version 1 / 2 files (written before provenance) still load: they have no L grid,
  no dev episodes and no weights. E1 from score files with them still works, with the overlap and
  weights checks skipped (a ``warning:`` line says so); every use that needs the weights (E1 with
  ``--exports`` and ``--calibration``, E2's CD, audit) is refused with "recalibrate". A version-3
  file carries every field; ``provenance: null`` (file and method) is a rule made by hand
  (``CalibrationFile()`` with no provenance, as tests do): it claims no origin, so it is used as
  given -- no overlap or weights check -- with a ``warning:`` line. E1 always writes provenance.
- A missing rule is ``MissingRuleError``: a ``ValueError`` (one ``error:`` line from the CLI) that
  is also the ``KeyError`` older callers catch.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from prismatic_cab.eval.core.calibration import CRITERIA, DEFAULT_L_GRID, check_criterion, validate_L_grid
from prismatic_cab.eval.core.metrics import DELTA
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.util.io import atomic_write_json

#: version 3 records provenance and the L grid (module docstring); version 2 the selection criterion; version 1
#: files (written before the option) are the paper's "f1"
CALIBRATION_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
_SHA256 = re.compile(r"[0-9a-f]{64}")


class CalibrationError(ValueError):
    """A calibration.json that this run cannot use (one ``error:`` line naming the file, the field and the way out)."""


class MissingRuleError(CalibrationError, KeyError):
    """No rule for a method: a refusal (``ValueError``) and the ``KeyError`` a lookup raised before."""

    def __str__(self) -> str:   # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


def _sha256_or_none(value: object, where: str, allow_none: bool) -> str | None:
    if value is None and allow_none:
        return None
    if not isinstance(value, str) or not _SHA256.fullmatch(value):
        raise CalibrationError(f"{where} is {value!r}; expected a sha256 (64 lowercase hex digits)"
                               + (" or null" if allow_none else ""))
    return value


def _exact_keys(d: object, keys: tuple[str, ...], where: str) -> dict:
    if not isinstance(d, dict):
        raise CalibrationError(f"{where} must be a JSON object with fields {list(keys)} or null")
    if set(d) != set(keys):
        raise CalibrationError(f"{where} has fields {sorted(d)}; expected {list(keys)}")
    return d


@dataclass(frozen=True)
class DevProvenance:
    """What a file's rules were fitted on: the dev bank's (or score file's) path and its episode ids."""

    source: str | None          # None: the dev records were handed over in memory
    episodes: tuple[str, ...]   # sorted

    def to_json(self) -> dict:
        return {"dev_source": self.source, "dev_episodes": list(self.episodes)}

    @classmethod
    def from_json(cls, d: object, where: str) -> DevProvenance:
        d = _exact_keys(d, ("dev_source", "dev_episodes"), where)
        if d["dev_source"] is not None and not isinstance(d["dev_source"], str):
            raise CalibrationError(f"{where}.dev_source is {d['dev_source']!r}; expected a path or null")
        eps = d["dev_episodes"]
        if not isinstance(eps, list) or not eps or not all(isinstance(e, str) and e for e in eps):
            raise CalibrationError(f"{where}.dev_episodes must be a non-empty list of episode ids")
        return cls(d["dev_source"], tuple(sorted(set(eps))))


@dataclass(frozen=True)
class MethodProvenance:
    """Where one method's rule came from: its dev score stream's sha256 and, from an export, its weights."""

    scores_sha256: str
    export: str | None = None           # the export folder (None: the method came from a score file)
    weights_sha256: str | None = None   # the export's manifest sha256 of model.safetensors

    def to_json(self) -> dict:
        return {"scores_sha256": self.scores_sha256, "export": self.export, "weights_sha256": self.weights_sha256}

    @classmethod
    def from_json(cls, d: object, where: str) -> MethodProvenance:
        d = _exact_keys(d, ("scores_sha256", "export", "weights_sha256"), where)
        scores = _sha256_or_none(d["scores_sha256"], f"{where}.scores_sha256", allow_none=False)
        weights = _sha256_or_none(d["weights_sha256"], f"{where}.weights_sha256", allow_none=True)
        if d["export"] is not None and not isinstance(d["export"], str):
            raise CalibrationError(f"{where}.export is {d['export']!r}; expected an export folder or null")
        if (d["export"] is None) != (weights is None):
            raise CalibrationError(f"{where}: export and weights_sha256 are given together (a rule from an "
                                   f"export) or both null (from a score file)")
        return cls(scores, d["export"], weights)


#: every field of a version-3 method entry (older files may lack all but rule, head and K)
ENTRY_FIELDS = ("rule", "head", "K", "readout", "dev", "grid", "learnable", "provenance")


@dataclass(frozen=True)
class CalibrationEntry:
    """What ``calibration.json`` keeps for one method."""

    method: str
    rule: SwitchRule
    head: str                   # "bpt", "binary", "hazard", "progress", "signed_distance", "score"
    K: int | None               # BPT window / proximity radius the scores were computed with
    readout: str | None = None  # BPT readout kernel ("full", ..., "learnable"); None for baselines
    dev: dict = field(default_factory=dict)
    grid: list = field(default_factory=list)
    learnable: dict | None = None  # LearnableReadout.to_json() for the learnable readout
    provenance: MethodProvenance | None = None  # None: made by hand, or read from a file older than version 3

    def to_json(self) -> dict:
        return {"rule": self.rule.to_json(), "head": self.head, "K": self.K, "readout": self.readout,
                "dev": self.dev, "grid": self.grid, "learnable": self.learnable,
                "provenance": self.provenance.to_json() if self.provenance is not None else None}

    @classmethod
    def from_json(cls, method: str, d: object, source: str, *, version: int, L_max: int) -> CalibrationEntry:
        """One method's entry of a file of ``version``; its rule is checked against itself (module docstring)."""
        where = f"{source}: methods.{method}"
        if not isinstance(d, dict):
            raise CalibrationError(f"{where} must be a JSON object")
        for key in (ENTRY_FIELDS if version >= 3 else ("rule", "head", "K")):
            if key not in d:
                raise CalibrationError(f"{where} is missing field {key!r}")
        if not isinstance(d["head"], str):
            raise CalibrationError(f"{where}.head must be a string, got {d['head']!r}")
        if d["K"] is not None and (isinstance(d["K"], bool) or not isinstance(d["K"], int)):
            raise CalibrationError(f"{where}.K must be an integer or null, got {d['K']!r}")
        readout = d.get("readout")   # version 1 / 2 files of baselines may leave it out (null)
        if readout is not None and not isinstance(readout, str):
            raise CalibrationError(f"{where}.readout must be a string or null, got {readout!r}")
        rule = SwitchRule.from_json(d["rule"], f"{where}.rule")
        # the score the rule switches on: the BPT readout, or (no readout: baselines, external scores) the head's;
        # a BPT entry without a readout names no kernel at all ("bpt" is none), so it is refused here too
        expected, what = (readout, "readout") if readout is not None else (d["head"], "head")
        if rule.kernel != expected:
            raise CalibrationError(f"{where}.rule.kernel is {rule.kernel!r}, but the entry's {what} is {expected!r}: "
                                   f"a rule switches on the score it was calibrated on; restore the file or "
                                   f"recalibrate on dev")
        if rule.L > L_max:
            grid = "its L_grid" if version >= 3 else \
                f"2 * delta, the largest L a grid may hold in a version-{version} file"
            raise CalibrationError(f"{where}.rule.L is {rule.L}, above {L_max} ({grid}); restore the file or "
                                   f"recalibrate on dev")
        provenance = None
        if version >= 3 and d["provenance"] is not None:
            provenance = MethodProvenance.from_json(d["provenance"], f"{where}.provenance")
        return cls(method=method, rule=rule, head=d["head"], K=d["K"], readout=readout,
                   dev=d.get("dev") or {}, grid=d.get("grid") or [], learnable=d.get("learnable"),
                   provenance=provenance)


def warn(message: str) -> None:
    """A ``warning:`` line on stderr: a check this run cannot make (the run goes on)."""
    print(f"warning: {message}", file=sys.stderr)


class CalibrationFile:
    """All methods' frozen rules; written once from dev, read (never rewritten) by test runs.

    ``L_grid`` None and ``provenance`` None are what a file older than version 3 holds (unknown);
    a file made in memory gets the default grid unless it names its own."""

    def __init__(self, entries: Mapping[str, CalibrationEntry] | None = None, delta: int = DELTA,
                 path: str | Path | None = None, criterion: str = "f1",
                 L_grid: Sequence[int] | None = DEFAULT_L_GRID, provenance: DevProvenance | None = None,
                 version: int = CALIBRATION_VERSION) -> None:
        self.entries: dict[str, CalibrationEntry] = dict(entries or {})
        self.delta = int(delta)
        self.path = Path(path) if path is not None else None
        self.criterion = check_criterion(criterion)
        self.L_grid = tuple(L_grid) if L_grid is not None else None
        self.provenance = provenance
        self.version = version

    def add(self, entry: CalibrationEntry) -> None:
        if entry.method in self.entries:
            raise ValueError(f"method {entry.method!r} is calibrated twice")
        self.entries[entry.method] = entry

    def to_json(self) -> dict:
        if self.L_grid is None:
            raise CalibrationError(f"{self.where()}: a version-{self.version} file has no L grid and cannot be "
                                   f"written as version {CALIBRATION_VERSION}; recalibrate on dev")
        return {"version": CALIBRATION_VERSION, "delta": self.delta, "criterion": self.criterion,
                "L_grid": list(self.L_grid),
                "provenance": self.provenance.to_json() if self.provenance is not None else None,
                "methods": {m: e.to_json() for m, e in self.entries.items()}}

    def save(self, path: str | Path) -> Path:
        self.path = atomic_write_json(path, self.to_json())
        return self.path

    @classmethod
    def load(cls, path: str | Path) -> CalibrationFile:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: calibration file not found (run E1 on a dev bank first)") from None
        except json.JSONDecodeError as e:
            raise CalibrationError(f"{path}: not valid JSON ({e})") from None
        if not isinstance(d, dict) or not isinstance(d.get("methods"), dict):
            raise CalibrationError(f"{path}: expected an object with a 'methods' mapping")
        version = d.get("version")
        if version not in READABLE_VERSIONS:
            raise CalibrationError(f"{path}: field 'version' is {version!r}, expected one of "
                                   f"{list(READABLE_VERSIONS)}")
        delta = d.get("delta")
        if isinstance(delta, bool) or not isinstance(delta, int) or delta < 0:
            raise CalibrationError(f"{path}: field 'delta' must be a non-negative integer, got {delta!r}")
        if version == 1:
            criterion = "f1"   # version 1 predates the option: every such file was chosen by the paper's F1
        elif d.get("criterion") not in CRITERIA:
            raise CalibrationError(f"{path}: field 'criterion' is {d.get('criterion')!r}, expected one of "
                                   f"{list(CRITERIA)}")
        else:
            criterion = d["criterion"]
        L_grid, provenance = None, None
        if version >= 3:
            for key in ("L_grid", "provenance"):
                if key not in d:
                    raise CalibrationError(f"{path}: a version-{version} file is missing field {key!r}")
            try:
                if not isinstance(d["L_grid"], list):
                    raise ValueError(f"expected a list of window lengths, got {d['L_grid']!r}")
                L_grid = validate_L_grid(d["L_grid"], delta)
            except ValueError as e:
                raise CalibrationError(f"{path}: field 'L_grid': {e}") from None
            if d["provenance"] is not None:
                provenance = DevProvenance.from_json(d["provenance"], f"{path}: provenance")
        L_max = max(L_grid) if L_grid is not None else 2 * delta
        entries = {m: CalibrationEntry.from_json(m, e, str(path), version=version, L_max=L_max)
                   for m, e in d["methods"].items()}
        return cls(entries, delta=delta, path=path, criterion=criterion, L_grid=L_grid, provenance=provenance,
                   version=version)

    def check_criterion(self, criterion: str) -> None:
        """Refuse to reuse this frozen file for a run that asks for another selection criterion."""
        if check_criterion(criterion) != self.criterion:
            raise CalibrationError(f"{self.where()}: field 'criterion' is {self.criterion!r} but this run has "
                                   f"--calibrate_by {criterion}; recalibrate on dev with --calibrate_by {criterion} "
                                   f"or pass --calibrate_by {self.criterion}")

    def where(self) -> str:
        """The file's path for refusal lines (or a name for one made in memory)."""
        return str(self.path) if self.path is not None else "<calibration in memory>"

    def _no_provenance(self) -> str:
        return (f"a version-{self.version} file, written before calibration.json recorded provenance"
                if self.version < 3 else "made by hand: provenance null")

    def check_test_episodes(self, episodes: Iterable[str], test_source: str) -> None:
        """Refuse a test split that shares an episode with the dev episodes these rules were fitted on."""
        if self.provenance is None:
            warn(f"{self.where()} has no provenance ({self._no_provenance()}): whether {test_source} shares "
                 f"episodes with its dev episodes is not checked; recalibrate on dev to have it checked")
            return
        shared = sorted(set(episodes) & set(self.provenance.episodes))
        if shared:
            raise CalibrationError(f"{test_source} shares episode {shared[0]!r} ({len(shared)} in all) with the dev "
                                   f"episodes {self.where()} was calibrated on: a rule is never evaluated on "
                                   f"episodes it was fitted on; evaluate another split, or recalibrate on a dev "
                                   f"bank disjoint from it")

    def check_weights(self, method: str, weights_sha256: str, export: str | Path) -> None:
        """Refuse ``method``'s rule for ``export`` unless it was calibrated on that export's weights."""
        e = self.entry(method)
        how = f"recalibrate on the dev bank with this export (evaluate.py --mode e1 --dev_bank DEV --exports " \
              f"[{export}])"
        if e.provenance is None:
            if self.version < 3:
                raise CalibrationError(f"{self.where()}: methods.{method} does not record the weights it was "
                                       f"calibrated on ({self._no_provenance()}), so it cannot be checked against "
                                       f"{export}; {how}")
            warn(f"{self.where()}: methods.{method} has no provenance ({self._no_provenance()}): it is used for "
                 f"{export} without a weights check")
            return
        saved = e.provenance.weights_sha256
        if saved is None:
            raise CalibrationError(f"{self.where()}: methods.{method}.provenance: the rule was calibrated on a score "
                                   f"file (no export weights recorded), not on {export}; {how}")
        if saved != weights_sha256:
            raise CalibrationError(f"{self.where()}: methods.{method} was calibrated on other weights (sha256 "
                                   f"{saved[:12]}... of {e.provenance.export}) than {export} (sha256 "
                                   f"{weights_sha256[:12]}...); a rule is only valid for the weights it was "
                                   f"calibrated on: {how}")

    def entry(self, method: str) -> CalibrationEntry:
        if method not in self.entries:
            raise MissingRuleError(f"{self.where()}: field 'methods' has no rule for method {method!r} "
                                   f"(calibrated: {sorted(self.entries)})")
        return self.entries[method]

    def rule_for(self, method: str, head: str, K: int | None, readout: str | None = None, *,
                 weights: tuple[str, str | Path] | None = None) -> SwitchRule:
        """The frozen rule of ``method``; refuses one calibrated for another head, K or readout and, with
        ``weights = (sha256, export)``, for other weights (``check_weights``)."""
        e = self.entry(method)
        checks = [("head", e.head, head), ("K", e.K, K)]
        if readout is not None:
            checks.append(("readout", e.readout, readout))
        for name, saved, wanted in checks:
            if saved != wanted:
                raise CalibrationError(f"{self.where()}: field 'methods.{method}.{name}' is {saved!r} but this run "
                                       f"has {name} = {wanted!r}; a rule calibrated for another {name} cannot be "
                                       f"reused")
        if weights is not None:
            self.check_weights(method, *weights)
        return e.rule
