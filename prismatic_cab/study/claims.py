"""The study's four claims (issue 11), judged mechanically from the numbers and their 95% CIs.

Why a module of its own: the verdicts must not drift from the tables, so they are computed, never written by hand.
The E1 claims (a) and (b) compare rows scored on the same test episodes, so they are judged from the *paired*
difference (``versus_controls.paired_against``: both rows resampled episode by episode, frozen dev rules): a claim
"holds" when the difference's CI lies wholly on its side of 0, "does not hold" when it lies wholly on the other, and
is "inconclusive" when it contains 0. Two rows' own CIs overlap far more often than their paired difference's
contains 0 (they share the bank's luck: which episodes hold an event, how early), so the overlap rule left claims
open that the same episodes decide. The E2 claims (c) and (d) compare different rollouts, bootstrapped each with
its own replicates (``eval/closed_loop/e2_metrics``), so they keep the two runs' own CIs: separated decides,
overlap is inconclusive (as is a missing number, e.g. no composite episode got to its first switch).
Issue 18 asks more of an inconclusive verdict: the numbers that make it so *and the lever that would decide it*.
The lever this module names is the bank size: CI half-widths shrink about as 1 / sqrt(episodes), so if the measured
gap held, ``h^2 / gap^2`` times the episodes would move a paired CI of half-width ``h`` off 0, and
``(h_a + h_b)^2 / gap^2`` would separate two overlapping CIs; a gap of 0 cannot be decided by more episodes (the
methods themselves must change).
"""

from __future__ import annotations

from prismatic_cab.eval.closed_loop.e2_types import E2Results
from prismatic_cab.eval.core.e1 import diff_cell
from prismatic_cab.eval.core.results import E1Results, MethodId
from prismatic_cab.study.presets import BPT_METHODS, METHODS

HOLDS, FAILS, OPEN = "holds", "does not hold", "inconclusive"


def pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def with_ci(value, ci) -> str:
    """A rate in percent with its CI, e.g. ``47.6 [31.6, 60.9]``."""
    if value is None:
        return "n/a"
    if not ci or ci[0] is None:
        return pct(value)
    return f"{pct(value)} [{pct(ci[0])}, {pct(ci[1])}]"


def method_key(results: E1Results, method: str, readout: str = "full") -> MethodId:
    """E1 row of a method: BPT exports get one row per readout (``cab/full``), baselines their name."""
    for key in (MethodId(method, readout), MethodId(method)):
        if str(key) in results.methods:
            return key
    raise KeyError(f"report: E1 results have no row for method {method!r} (rows: {sorted(results.methods)})")


def _measured(cell: tuple) -> bool:
    value, ci = cell
    return value is not None and bool(ci) and None not in ci


def better(a: tuple, b: tuple, lower_is_better: bool) -> str:
    """Is a better than b? Each is (value, [lo, hi]); separated CIs decide, overlap is inconclusive."""
    if not (_measured(a) and _measured(b)):
        return OPEN
    (_, ca), (_, cb) = a, b
    if lower_is_better:
        return HOLDS if ca[1] < cb[0] else FAILS if cb[1] < ca[0] else OPEN
    return HOLDS if ca[0] > cb[1] else FAILS if cb[0] > ca[1] else OPEN


def episodes_to_separate(a: tuple, b: tuple) -> float | None:
    """How many times the bank's episodes would separate the CIs of ``a`` and ``b`` if the measured gap held
    (half-widths ~ 1 / sqrt(n)); None where either is unmeasured or the gap is 0 (more episodes cannot decide it)."""
    if not (_measured(a) and _measured(b)):
        return None
    (va, ca), (vb, cb) = a, b
    gap, spread = abs(va - vb), (ca[1] - ca[0]) / 2 + (cb[1] - cb[0]) / 2
    return None if gap == 0 else max(1.0, (spread / gap) ** 2)


def _paired_measured(diff: dict) -> bool:
    return diff["diff"] is not None and bool(diff["ci"]) and None not in diff["ci"]


def paired_verdict(diff: dict, lower_is_better: bool) -> str:
    """Is a better than b, from the paired difference a - b (``{"diff", "ci"}``)? A CI wholly on a's side of 0
    holds, wholly on the other side does not hold, one containing 0 (or unmeasured) is inconclusive."""
    if not _paired_measured(diff):
        return OPEN
    lo, hi = diff["ci"]
    if lower_is_better:
        return HOLDS if hi < 0 else FAILS if lo > 0 else OPEN
    return HOLDS if lo > 0 else FAILS if hi < 0 else OPEN


def paired_episodes_to_decide(diff: dict) -> float | None:
    """How many times the bank's episodes would move the paired CI off 0 if the measured difference held
    (half-width ~ 1 / sqrt(n)); None where unmeasured or the difference is 0 (more episodes cannot decide it)."""
    if not _paired_measured(diff) or diff["diff"] == 0:
        return None
    lo, hi = diff["ci"]
    return max(1.0, ((hi - lo) / 2 / abs(diff["diff"])) ** 2)


def all_of(verdicts: list[str]) -> str:
    if verdicts and all(v == HOLDS for v in verdicts):
        return HOLDS
    return FAILS if FAILS in verdicts else OPEN


def deciding_lever(pairs: list[tuple[str, tuple, tuple, str]]) -> str:
    """For each inconclusive comparison of a claim, what would decide it (see the module docstring)."""
    parts = []
    for name, a, b, verdict in pairs:
        if verdict != OPEN:
            continue
        if not (_measured(a) and _measured(b)):
            parts.append(f"{name}: not measured (no value or CI)")
            continue
        factor = episodes_to_separate(a, b)
        parts.append(f"{name}: gap 0, more episodes cannot decide it" if factor is None else
                     f"{name}: gap {pct(abs(a[0] - b[0]))} points, about {factor:.1f}x the episodes if it held")
    return "; ".join(parts)


def paired_lever(pairs: list[tuple[str, dict, str]]) -> str:
    """For each inconclusive paired comparison ``(name, diff, verdict)``, what would decide it."""
    parts = []
    for name, diff, verdict in pairs:
        if verdict != OPEN:
            continue
        factor = paired_episodes_to_decide(diff)
        if not _paired_measured(diff):
            parts.append(f"{name}: not measured (no paired difference or CI)")
        elif factor is None:
            parts.append(f"{name}: difference 0, more episodes cannot decide it")
        else:
            parts.append(f"{name}: paired difference {diff_cell(diff)} points, about {factor:.1f}x the "
                         "episodes if it held")
    return "; ".join(parts)


def e1_cell(e1: E1Results, key: MethodId | str, metric: str) -> tuple:
    row = e1.row(key)
    return row.test.value(metric), row.ci_of(metric)


def _e2_cell(e2: E2Results, export: str, switching: str, metric: str) -> tuple:
    e = e2.entry(export, switching)
    return (None, None) if e is None else e.cell(metric)


def _claim(text: str, pairs: list[tuple[str, tuple, tuple, str]], numbers: str) -> dict:
    verdicts = [v for *_, v in pairs]
    return {"claim": text, "verdict": all_of(verdicts), "numbers": numbers, "lever": deciding_lever(pairs)}


def _paired_claim(text: str, pairs: list[tuple[str, dict, str]], numbers: str) -> dict:
    paired = "; ".join(f"paired {name} {diff_cell(diff)}" for name, diff, _ in pairs)
    return {"claim": text, "verdict": all_of([v for *_, v in pairs]), "numbers": f"{numbers}; {paired}",
            "lever": paired_lever(pairs)}


def e1_comparisons(e1: E1Results) -> dict[str, tuple[MethodId, list[MethodId], str]]:
    """The E1 rows claims (a) and (b) compare, as (row, the rows it is compared with, metric): the paired
    differences row - other the report computes for them (``versus_controls.paired_against``)."""
    when = method_key(e1, "cab_when")
    full = method_key(e1, "cab", "full")
    return {"a": (when, [method_key(e1, m) for m in METHODS if m != "cab_when"], "r_worst"),
            "b": (full, [method_key(e1, "cab", r) for r in ("before", "after")], "f1")}


def claims(e1: E1Results, e2: E2Results, paired: dict[str, dict]) -> list[dict]:
    """Claims (a)-(d) with their verdicts, numbers and (where inconclusive) the lever that would decide them.
    ``paired`` maps ``"row - other"`` to its paired differences by metric for every pair of ``e1_comparisons``."""
    def diff(row, other, metric) -> dict:
        key = f"{row} - {other}"
        if key not in paired:
            raise KeyError(f"report: no paired difference {key!r} for the claims (have: {sorted(paired)})")
        return paired[key][metric]
    out, compared = [], e1_comparisons(e1)
    for claim, text, lower in (("a", "(a) CaB-When has the lowest R_worst of the six", True),
                               ("b", "(b) the full kernel beats before-only and after-only on E1 F1", False)):
        row, others, metric = compared[claim]
        diffs = {k: diff(row, k, metric) for k in others}
        pairs = [(f"{row} - {k}", d, paired_verdict(d, lower)) for k, d in diffs.items()]
        cells = "; ".join(f"{k} {with_ci(*e1_cell(e1, k, metric))}" for k in [row, *others])
        out.append(_paired_claim(text, pairs, cells))

    def e2m(export, switching, metric):
        return _e2_cell(e2, export, switching, metric)
    pairs = [(f"{m} CD vs FS", e2m(m, "cd", "overrun"), e2m(m, "fs", "overrun"),
              better(e2m(m, "cd", "overrun"), e2m(m, "fs", "overrun"), lower_is_better=True)) for m in BPT_METHODS]
    out.append(_claim("(c) CD cuts Overrun against FS", pairs,
                      "; ".join(f"{m} {s.upper()} {with_ci(*e2m(m, s, 'overrun'))}" for m in BPT_METHODS
                                for s in ("fs", "cd"))))
    # ">=": holds when How-ON is separated above, fails when separated below
    pairs = [(f"cab vs cab_when {s.upper()}", e2m("cab", s, "composite_sr"), e2m("cab_when", s, "composite_sr"),
              better(e2m("cab", s, "composite_sr"), e2m("cab_when", s, "composite_sr"), lower_is_better=False))
             for s in ("fs", "cd")]
    out.append(_claim("(d) How-ON >= How-OFF on Composite-SR", pairs,
                      "; ".join(f"{m} {s.upper()} {with_ci(*e2m(m, s, 'composite_sr'))}" for s in ("fs", "cd")
                                for m in ("cab", "cab_when"))))
    return out


def scripted_overrun(results: E2Results) -> dict[str, dict]:
    """Per export: Overrun (value, CI) under FS and CD with scripted control, and whether CD cuts it; with CD's
    Premature and both Composite-SRs beside it (an Overrun cut by switching too early is not a better switch)."""
    rows: dict[str, dict] = {}
    for e in results.entries:
        cells = {m: e.cell(m) for m in ("overrun", "premature", "composite_sr")}
        rows.setdefault(e.export, {})[e.switching] = cells
    return {m: {"cd": r["cd"]["overrun"], "fs": r["fs"]["overrun"], "cd_premature": r["cd"]["premature"],
                "cd_composite_sr": r["cd"]["composite_sr"], "fs_composite_sr": r["fs"]["composite_sr"],
                "verdict": better(r["cd"]["overrun"], r["fs"]["overrun"], lower_is_better=True)}
            for m, r in rows.items() if "fs" in r and "cd" in r}
