"""Dev-only calibration of one global switching rule (theta, L) per method, and the frozen ``calibration.json``.

Why an exact search: with switching OFF an episode's E1 outcome depends on theta only through
two numbers, the maximum of S_t over the whole episode (has_any_trigger iff max >= theta) and,
for event episodes, the maximum inside the +-Delta window (hit_in_window iff max >= theta). The
dev F1 is therefore a step function of theta that only changes at those per-episode maxima, so
every maximum is a candidate and nothing between them can do better. TP(theta) and FP(theta) for
all candidates come from two sorted arrays and ``searchsorted`` (O(N log N) per L).

Selection (paper appendix "Calibration protocol" + issue section 3): maximise dev Completion-F1;
ties -> lower dev False Completion -> smaller L -> larger theta. Deterministic: F1 is compared as
the float 2TP / (2TP + FP + FN), which is bit-identical for equal ratios of integers.

``criterion="oneshot_f1"`` (an option; the paper's ``"f1"`` is the default) maximises the dev F1 of
the *first* trigger instead (``metrics.oneshot_outcome``), with the same tie-breaks. It is exact by
the same argument: an event episode's first trigger lies in the window iff a < theta <= b, with a
the maximum of S_t before the window (-inf if the window starts at step 0) and b the maximum up to
the window's end; it is premature iff theta <= a and late iff theta > b; a no-event episode fires
iff theta <= its maximum. Candidates are every distinct value of S_t of the dev streams for each L.

Choices where the paper is silent (written down here):
- theta candidates are only the per-episode maxima (all inside the dev min-max range of S_t, as
  the paper asks); "never trigger" is not a candidate, so a bank without events still yields a
  rule (F1 = 0, the largest maximum: fewest false completions).
- False Completion of a dev bank without no-event episodes is undefined; for the tie-break it
  counts as 0 for every candidate (FP = 0 there anyway), so the next keys decide.
- Every L of the grid must satisfy 1 <= L <= 2 * Delta (the paper's "up to about 2 Delta").
- ``calibration.json`` also keeps, per method, the best (theta, F1, False Completion) of every L
  of the grid (``grid``), so the choice can be audited without the dev bank.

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

import numpy as np

from prismatic_cab.eval.core.metrics import DELTA, e1_from_counts, indicators_from_triggers, nan_to_none, window_bounds
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers
from prismatic_cab.util.io import atomic_write_json

DEFAULT_L_GRID: tuple[int, ...] = (1, 2, 4, 8, 12, 16, 24, 32, 40)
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
#: dev metric a rule is chosen by: the paper's Completion-F1, or the F1 of the first trigger (one-shot)
CRITERIA: tuple[str, ...] = ("f1", "oneshot_f1")


def validate_L_grid(L_grid: Sequence[int], delta: int = DELTA) -> tuple[int, ...]:
    grid = tuple(L_grid)
    if not grid:
        raise ValueError("the L grid is empty; give at least one window length")
    for L in grid:
        if isinstance(L, bool) or not isinstance(L, (int, np.integer)) or not 1 <= L <= 2 * delta:
            raise ValueError(f"L grid value {L!r} must be an integer in [1, 2*Delta = {2 * delta}]")
    if len(set(grid)) != len(grid):
        raise ValueError(f"L grid {list(grid)} has duplicates")
    return tuple(sorted(int(L) for L in grid))


def episode_maxima(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], L: int,
                   delta: int = DELTA) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: max S_t over the episode, and max S_t inside the window (-inf for no-event)."""
    if len(scores) != len(t_stars):
        raise ValueError(f"{len(scores)} score streams but {len(t_stars)} t* values")
    whole = np.empty(len(scores))
    window = np.full(len(scores), -np.inf)
    for i, (s, t_star) in enumerate(zip(scores, t_stars)):
        S = aggregate(s, L)
        if S.size == 0:
            raise ValueError(f"episode {i} has an empty score stream")
        whole[i] = S.max()
        if t_star is not None:
            lo, hi = window_bounds(int(t_star), S.size, delta)
            window[i] = S[lo:hi + 1].max()
    return whole, window


def _count_at_least(sorted_values: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    return sorted_values.size - np.searchsorted(sorted_values, thresholds, side="left")


def selection_order(f1: np.ndarray, false_completion: np.ndarray, L: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Candidate indices, best first: higher F1, then lower False Completion, smaller L, larger theta."""
    fc_key = np.nan_to_num(np.asarray(false_completion, dtype=np.float64), nan=0.0)
    return np.lexsort((-np.asarray(theta, dtype=np.float64), np.asarray(L), fc_key,
                       -np.asarray(f1, dtype=np.float64)))  # np.lexsort: the last key is the primary one


@dataclass(frozen=True)
class Calibration:
    """The chosen rule, the dev metrics that chose it and the best candidate of every L."""

    rule: SwitchRule
    dev: dict
    grid: list[dict]


def check_criterion(criterion: str) -> str:
    if criterion not in CRITERIA:
        raise ValueError(f"calibrate_by: expected one of {list(CRITERIA)}, got {criterion!r}")
    return criterion


def oneshot_bounds(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], L: int,
                   delta: int = DELTA) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per episode (a, b, whole) of the one-shot search (module docstring), and every S_t value."""
    a = np.full(len(scores), -np.inf)
    b = np.full(len(scores), -np.inf)
    whole = np.empty(len(scores))
    values = []
    for i, (s, t_star) in enumerate(zip(scores, t_stars)):
        S = aggregate(s, L)
        if S.size == 0:
            raise ValueError(f"episode {i} has an empty score stream")
        whole[i] = S.max()
        values.append(S)
        if t_star is not None:
            lo, hi = window_bounds(int(t_star), S.size, delta)
            a[i] = S[:lo].max() if lo > 0 else -np.inf
            b[i] = S[:hi + 1].max()
    return a, b, whole, np.unique(np.concatenate(values))


def _oneshot_candidates(scores, t_stars, grid, delta, has_event) -> dict[str, np.ndarray]:
    cand = {k: [] for k in ("L", "theta", "tp", "fp")}
    for L in grid:
        a, b, whole, thetas = oneshot_bounds(scores, t_stars, L, delta)
        tp = _count_at_least(np.sort(b[has_event]), thetas) - _count_at_least(np.sort(a[has_event]), thetas)
        cand["L"].append(np.full(thetas.size, L))
        cand["theta"].append(thetas)
        cand["tp"].append(tp)
        cand["fp"].append(_count_at_least(np.sort(whole[~has_event]), thetas))
    return {k: np.concatenate(v) for k, v in cand.items()}


def calibrate(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], kernel: str, *,
              L_grid: Sequence[int] = DEFAULT_L_GRID, delta: int = DELTA, H: int = 0,
              criterion: str = "f1") -> Calibration:
    """Exact dev search of (theta, L) for one method's score streams (switching OFF), by ``criterion``."""
    grid = validate_L_grid(L_grid, delta)
    if not len(scores):
        raise ValueError("calibration needs at least one dev episode")
    if check_criterion(criterion) == "oneshot_f1":
        return _calibrate_oneshot(scores, t_stars, kernel, grid, delta, H)
    has_event = np.array([t is not None for t in t_stars], dtype=bool)
    n_event, n_none = int(has_event.sum()), int((~has_event).sum())
    cand = {k: [] for k in ("L", "theta", "tp", "fp")}
    for L in grid:
        whole, window = episode_maxima(scores, t_stars, L, delta)
        thetas = np.unique(np.concatenate([whole, window[has_event]]))
        tp = _count_at_least(np.sort(window[has_event]), thetas)
        fp = _count_at_least(np.sort(whole[~has_event]), thetas)
        cand["L"].append(np.full(thetas.size, L))
        cand["theta"].append(thetas)
        cand["tp"].append(tp)
        cand["fp"].append(fp)
    L_arr, theta, tp, fp = (np.concatenate(cand[k]) for k in ("L", "theta", "tp", "fp"))
    fn, tn = n_event - tp, n_none - fp
    rates = e1_from_counts(tp, fn, fp, tn)
    f1 = rates["f1"]
    order = selection_order(f1, rates["false_completion"], L_arr, theta)
    best = int(order[0])
    rule = SwitchRule(kernel=kernel, theta=float(theta[best]), L=int(L_arr[best]), H=H)
    dev = {"tp": int(tp[best]), "fn": int(fn[best]), "fp": int(fp[best]), "tn": int(tn[best]),
           "n_episodes": len(scores), **{k: nan_to_none(v[best]) for k, v in rates.items()}}
    per_L = []
    for L in grid:
        i = next(int(j) for j in order if L_arr[j] == L)
        per_L.append({"L": L, "theta": float(theta[i]), "f1": float(f1[i]),
                      "false_completion": nan_to_none(rates["false_completion"][i])})
    return Calibration(rule=rule, dev=dev, grid=per_L)


def _calibrate_oneshot(scores, t_stars, kernel, grid, delta, H) -> Calibration:
    has_event = np.array([t is not None for t in t_stars], dtype=bool)
    n_event, n_none = int(has_event.sum()), int((~has_event).sum())
    c = _oneshot_candidates(scores, t_stars, grid, delta, has_event)
    rates = e1_from_counts(c["tp"], n_event - c["tp"], c["fp"], n_none - c["fp"])
    order = selection_order(rates["f1"], rates["false_completion"], c["L"], c["theta"])
    best = int(order[0])
    rule = SwitchRule(kernel=kernel, theta=float(c["theta"][best]), L=int(c["L"][best]), H=H)
    per_L = []
    for L in grid:
        i = next(int(j) for j in order if c["L"][j] == L)
        per_L.append({"L": L, "theta": float(c["theta"][i]), "oneshot_f1": float(rates["f1"][i]),
                      "false_completion": nan_to_none(rates["false_completion"][i])})
    return Calibration(rule=rule, dev=rule_dev_metrics(scores, t_stars, rule, delta), grid=per_L)


def rule_dev_metrics(scores: Sequence[np.ndarray], t_stars: Sequence[int | None], rule: SwitchRule,
                     delta: int = DELTA) -> dict:
    """The paper's dev counts and rates of a chosen rule, replayed on the dev streams."""
    fired = [triggers(s, rule) for s in scores]
    ind = indicators_from_triggers(fired, t_stars, ["dev:episode"] * len(scores), delta)
    tp, fn, fp, tn = (int(x) for x in ind.outcome_columns().sum(axis=0))
    rates = e1_from_counts(tp, fn, fp, tn)
    return {"tp": tp, "fn": fn, "fp": fp, "tn": tn, "n_episodes": len(scores),
            **{k: nan_to_none(v) for k, v in rates.items()}}


# ------------------------------------------------------------------------------ calibration.json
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
