"""The study's four claims (issue 11), judged mechanically from the numbers and their 95% CIs.

Why a module of its own: the verdicts must not drift from the tables, so they are computed, never written by hand:
a claim "holds" when the CIs separate in its favour, "does not hold" when they separate against it, and is
"inconclusive" when they overlap (or a number is missing, e.g. no composite episode got to its first switch).
Issue 18 asks more of an inconclusive verdict: the numbers that make it so *and the lever that would decide it*.
For a comparison whose CIs overlap, the lever this module names is the bank size: CI half-widths shrink about as
1 / sqrt(episodes), so if the measured gap held, ``(h_a + h_b)^2 / gap^2`` times the episodes would separate them; a
gap of 0 cannot be decided by more episodes (the methods themselves must change).
"""

from __future__ import annotations

from prismatic_cab.eval.closed_loop.e2_types import E2Results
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


def e1_cell(e1: E1Results, key: MethodId | str, metric: str) -> tuple:
    row = e1.row(key)
    return row.test.value(metric), row.ci_of(metric)


def _e2_cell(e2: E2Results, export: str, switching: str, metric: str) -> tuple:
    e = e2.entry(export, switching)
    return (None, None) if e is None else e.cell(metric)


def _claim(text: str, pairs: list[tuple[str, tuple, tuple, str]], numbers: str) -> dict:
    verdicts = [v for *_, v in pairs]
    return {"claim": text, "verdict": all_of(verdicts), "numbers": numbers, "lever": deciding_lever(pairs)}


def claims(e1: E1Results, e2: E2Results) -> list[dict]:
    """Claims (a)-(d) with their verdicts, numbers and (where inconclusive) the lever that would decide them."""
    when = method_key(e1, "cab_when")
    others = [method_key(e1, m) for m in METHODS if m != "cab_when"]
    r_worst = {k: e1_cell(e1, k, "r_worst") for k in [when, *others]}
    pairs = [(f"{when} vs {k}", r_worst[when], r_worst[k], better(r_worst[when], r_worst[k], True)) for k in others]
    out = [_claim("(a) CaB-When has the lowest R_worst of the six", pairs,
                  "; ".join(f"{k} {with_ci(*v)}" for k, v in r_worst.items()))]
    full, ablated = method_key(e1, "cab", "full"), [method_key(e1, "cab", r) for r in ("before", "after")]
    f1 = {k: e1_cell(e1, k, "f1") for k in [full, *ablated]}
    pairs = [(f"{full} vs {k}", f1[full], f1[k], better(f1[full], f1[k], False)) for k in ablated]
    out.append(_claim("(b) the full kernel beats before-only and after-only on E1 F1", pairs,
                      "; ".join(f"{k} {with_ci(*v)}" for k, v in f1.items())))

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
