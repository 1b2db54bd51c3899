"""The levers tried against the study's missed targets: a ledger (JSON Lines) checked line by line and shown under
the targets table, each missed target with every lever measured against it and how far that lever moved it.

Why a ledger beside the study rather than numbers the report computes: issue 18 asks that where a target is missed
the report say which levers were tried and how far each moved it, and most levers were measured outside any one
study (a sweep row, a retraining scored on a study's banks), so the study cannot recompute them. What it can do is
refuse a ledger that files a lever under a target the report does not have, or a line without its before / after
numbers, its setting or its source, and put each missed target's levers where the miss is read. The ledger is
``docs/results/testbed_levers.jsonl`` (``run_study.py --levers``); its numbers are as their sources print them:
rates and F1 in percent, AUROC as a fraction.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.study.targets import Target

#: every field of a ledger line and the JSON type it must have (``difference`` may also be null)
FIELDS: dict[str, type | tuple[type, ...]] = {
    "target": str, "lever": str, "change": str, "measured_row": str, "setting": str, "before": (int, float),
    "after": (int, float), "difference": dict, "adopted": bool, "date": str, "source": str}


class LedgerError(ValueError):
    pass


@dataclass(frozen=True)
class Difference:
    """A lever's measured difference (after minus before) with its 95% CI; ``paired`` when both rows were scored on
    the same episodes and resampled together."""

    value: float
    ci: tuple[float, float]
    paired: bool

    def text(self, digits: int) -> str:
        low, high = self.ci
        return f"{self.value:+.{digits}f} [{low:+.{digits}f}, {high:+.{digits}f}]" + ("" if self.paired else
                                                                                      " (unpaired)")


@dataclass(frozen=True)
class Lever:
    """One ledger line: a change tried, on which row and setting, and the target quantity before and after it."""

    target: str
    lever: str
    change: str
    measured_row: str
    setting: str
    before: float
    after: float
    difference: Difference | None
    adopted: bool
    date: str
    source: str


def _number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _difference(d: object, where: str) -> Difference | None:
    if d is None:
        return None
    keys = {"value", "ci", "paired"}
    if not isinstance(d, dict) or set(d) != keys:
        raise LedgerError(f"{where}: field 'difference': expected null or an object with exactly {sorted(keys)}, "
                          f"got {d!r}")
    ci = d["ci"]
    if not (_number(d["value"]) and isinstance(ci, list) and len(ci) == 2 and all(map(_number, ci))
            and ci[0] <= d["value"] <= ci[1] and isinstance(d["paired"], bool)):
        raise LedgerError(f"{where}: field 'difference': expected a finite value inside its ci [low, high] and a "
                          f"boolean 'paired', got {d!r}")
    return Difference(float(d["value"]), (float(ci[0]), float(ci[1])), d["paired"])


def parse_lever(d: object, where: str, targets: set[str] | None) -> Lever:
    """One ledger line; ``targets`` are the keys the report has (``Target.key``), None before there is a report (the
    study's start checks everything else, so a bad ledger stops it at once, not hours later at the report)."""
    if not isinstance(d, dict):
        raise LedgerError(f"{where}: expected a JSON object with fields {list(FIELDS)}")
    missing, extra = [k for k in FIELDS if k not in d], sorted(set(d) - set(FIELDS))
    if missing or extra:
        raise LedgerError(f"{where}: " + (f"missing field {missing[0]!r}" if missing else f"unknown field {extra[0]!r}")
                          + f" (a ledger line has exactly {list(FIELDS)})")
    for name, kind in FIELDS.items():
        value = d[name]
        if name == "difference":
            continue
        if not isinstance(value, kind) or (kind is str and not value.strip()) or (
                kind == (int, float) and not _number(value)):
            expected = "a finite number" if kind == (int, float) else "a non-empty string" if kind is str else \
                "true or false"
            raise LedgerError(f"{where}: field {name!r}: expected {expected}, got {value!r}")
    if targets is not None and d["target"] not in targets:
        raise LedgerError(f"{where}: field 'target': {d['target']!r} is not a target of this report; expected one "
                          f"of {sorted(targets)}")
    lever = Lever(d["target"], d["lever"], d["change"], d["measured_row"], d["setting"], float(d["before"]),
                  float(d["after"]), _difference(d["difference"], where), d["adopted"], d["date"], d["source"])
    fraction = "AUROC" in lever.target   # the only target read as a fraction; the rest are percent
    if fraction and not (0.0 <= lever.before <= 1.0 and 0.0 <= lever.after <= 1.0):
        raise LedgerError(f"{where}: fields 'before' / 'after': an AUROC is a fraction in [0, 1], got "
                          f"{lever.before} / {lever.after}")
    rounding = 0.0015 if fraction else 0.15   # three numbers each printed to 3 decimals / 1 decimal
    if lever.difference is not None and abs(lever.difference.value - (lever.after - lever.before)) > rounding:
        raise LedgerError(f"{where}: field 'difference': {lever.difference.value} is not after - before "
                          f"({lever.after} - {lever.before}) within rounding")
    return lever


def load_levers(path: Path, targets: set[str] | None) -> list[Lever]:
    """Every line of the ledger ``path`` (blank lines skipped); the first bad line stops it, named ``path:line``."""
    if not path.is_file():
        raise LedgerError(f"levers: {path} does not exist (expected a JSON Lines lever ledger)")
    levers = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            d = json.loads(line)
        except json.JSONDecodeError as err:
            raise LedgerError(f"{where}: not JSON ({err.msg})") from None
        levers.append(parse_lever(d, where, targets))
    if not levers:
        raise LedgerError(f"levers: {path} holds no lever")
    return levers


def _toward(lever: Lever, target: Target, percent: bool) -> bool:
    """Whether the lever moved the quantity toward the target's goal: lower for an "<=" goal, nearer the band's
    middle for a two-sided one (the ledger's values in percent where the table shows percent), higher otherwise."""
    if target.band is not None:
        middle = sum(target.band) / 2 * (100 if percent else 1)
        return abs(lever.after - middle) < abs(lever.before - middle)
    return lever.after < lever.before if target.goal.startswith("<=") else lever.after > lever.before


def levers_section(levers: list[Lever] | None, rows: list[tuple[Target, bool]], ledger: str) -> list[str]:
    """Under the targets table: each missed target, the levers filed under it (date order) or that none was; the
    sources (sections of the sweep document) numbered once below."""
    L = ["", "### Levers tried on the missed targets", ""]
    if levers is None:
        return L + ["No lever ledger was given to this report (`run_study.py --levers FILE`)."]
    missed = [(t, percent) for t, percent in rows if t.met is False]
    L.append(f"From the ledger `{ledger}` ({len(levers)} measurements; before / after as their sources print them: "
             "percent, AUROC as a fraction; \"adopted\": the `full` preset uses it; S<n>: the sources below). A "
             "lever measured on another row (CaB-When, a sweep's model) or another bank says so in its row and "
             "setting columns.")
    sources: dict[str, int] = {}
    for target, percent in missed:
        digits = 1 if percent else 3
        filed = sorted((lv for lv in levers if lv.target == target.key), key=lambda lv: lv.date)
        if not filed:
            L += ["", f"**{target.what}** (goal {target.goal}): no lever measured against it."]
            continue
        toward = sum(_toward(lv, target, percent) for lv in filed)
        L += ["", f"**{target.what}** (goal {target.goal}): {len(filed)} lever(s), {toward} moved it toward the goal.",
              "", "| lever | change | row | setting | before | after | difference [95% CI] | adopted | date | source |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for lv in filed:
            ref = sources.setdefault(lv.source, len(sources) + 1)
            L.append(f"| {lv.lever} | `{lv.change}` | {lv.measured_row} | {lv.setting} | {lv.before:.{digits}f} | "
                     f"{lv.after:.{digits}f} | {'n/a' if lv.difference is None else lv.difference.text(digits)} | "
                     f"{'yes' if lv.adopted else 'no'} | {lv.date} | S{ref} |")
    if sources:
        L += ["", "Sources: " + "; ".join(f"S{n}: {src}" for src, n in sources.items()) + "."]
    unused = sorted({lv.target for lv in levers} - {t.key for t, _ in missed})
    if unused:
        L += ["", "Levers filed under targets this study meets (not shown): " + ", ".join(unused) + "."]
    return L
