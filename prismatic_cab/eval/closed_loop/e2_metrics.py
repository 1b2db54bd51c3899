"""E2 summary: closed-loop rates per (export, switching) with hierarchical-bootstrap CIs, and Table 2.

Why separate from the runner: the E2 runner appends one record per finished episode; this
module turns any set of those records into the reported numbers, so a resumed or merged run is
summarised the same way. Formulas live in ``metrics`` (``e2_indicators``); resampling in
``bootstrap`` (episodes within each task tuple, per-tuple counts fixed).

Entry (``e2_types.E2Entry``): ``{"export", "switching", "how", "single_sr", "composite_sr", "sr2_given_1", "premature",
"overrun", "hit", "n_episodes", "n_single", "n_composite", "n_first_done", "n_timed", "ci": {metric: [lo, hi]}}``,
fractions in [0, 1], null where undefined (e.g. composite rates of a single-task-only run).
``n_first_done`` counts the composites whose sub-task 1 succeeded in closed loop (SR_{2|1}'s
denominator), ``n_timed`` those with an offline t* (the timing rates' denominator; see ``metrics``).

Choices where the issue is silent (written down here):
- Entries are in order of first appearance of their (export, switching) pair; each pair is
  bootstrapped with its own seed-derived replicates (different rollouts are not paired).
- ``how`` maps an export to True (How-ON) / False (How-OFF); a record's own ``how`` field is used
  when the mapping does not name its export. The When x How table (paper Table 2) is written
  only when both How variants are present, each from one export (with several exports per
  variant its rows could not say whose they are); rows are FS before CD, OFF before ON.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from prismatic_cab.eval.closed_loop.e2_types import E2Entry
from prismatic_cab.eval.core.bootstrap import (
    DEFAULT_REPLICATES,
    ci_pair,
    format_pm,
    percentile_ci,
    replicate_weights,
    weighted_sums,
)
from prismatic_cab.eval.core.metrics import DELTA, E2_METRICS, e2_from_counts, e2_indicators, nan_to_none

_SWITCHING_ORDER = {"fs": 0, "cd": 1}
_SWITCHING_LABEL = {"fs": "FS", "cd": "CD", "off": "OFF"}
_LOWER_BETTER = ("premature", "overrun")


def summarize_entry(records: Sequence[Mapping], n_boot: int = DEFAULT_REPLICATES, seed: int = 0,
                    delta: int = DELTA) -> dict:
    """Rates, counts and CIs of one (export, switching) run."""
    ind = e2_indicators(records, delta)
    counts = ind.counts()
    point = e2_from_counts(counts)
    reps = e2_from_counts(weighted_sums(replicate_weights(ind.strata, n_boot, seed), ind.columns))
    out = {m: nan_to_none(point[m]) for m in E2_METRICS}
    out.update({"n_episodes": len(records), "n_single": int(counts[1]), "n_composite": int(counts[3]),
                "n_first_done": int(counts[5]), "n_timed": int(counts[7])})
    ci = {}
    for m in E2_METRICS:
        lo, hi = percentile_ci(reps[m])
        ci[m] = ci_pair(lo, hi)
    out["ci"] = ci
    return out


def summarize_e2(episodes: Sequence[Mapping], bootstrap: int = DEFAULT_REPLICATES, seed: int = 0, *,
                 delta: int = DELTA, how: Mapping[str, bool] | None = None) -> dict:
    """``{"entries": [...], "table_md": str}`` over episode records with ``export`` and ``switching``."""
    runs: dict[tuple[str, str], list[Mapping]] = {}
    for i, r in enumerate(episodes):
        for field in ("export", "switching"):
            if field not in r:
                raise ValueError(f"episode record {i}: missing field {field!r}")
        runs.setdefault((str(r["export"]), str(r["switching"])), []).append(r)
    entries = []
    for k, ((export, switching), recs) in enumerate(runs.items()):
        flag = (how or {}).get(export, recs[0].get("how"))
        summary = summarize_entry(recs, bootstrap, seed + k, delta)
        entries.append(E2Entry(export, switching, None if flag is None else bool(flag),
                               {m: summary[m] for m in E2_METRICS}, *(summary[c] for c in E2Entry.COUNTS),
                               summary["ci"]))
    return {"entries": [e.to_json() for e in entries], "table_md": e2_table(entries), "n_bootstrap": int(bootstrap),
            "seed": seed, "delta": delta}


def _cell(entry: E2Entry, metric: str, best: float | None) -> str:
    value, ci = entry.cell(metric)
    text = format_pm(value, ci)
    return f"**{text}**" if best is not None and value == best else text


def _best(entries: Sequence[E2Entry], metric: str, pick) -> float | None:
    vals = [e.rates[metric] for e in entries if e.rates[metric] is not None]
    return pick(vals) if vals else None


def _typed(entries: Sequence[E2Entry | Mapping]) -> list[E2Entry]:
    return [e if isinstance(e, E2Entry) else E2Entry.from_json(e, f"E2 entry {i}") for i, e in enumerate(entries)]


def e2_table(entries: Sequence[E2Entry | Mapping]) -> str:
    """All entries (Single / Composite / SR_{2|1} / timing), then the When x How table when both How are present."""
    entries = _typed(entries)
    bests = {m: _best(entries, m, min if m in _LOWER_BETTER else max) for m in E2_METRICS}
    lines = ["| Export | Switching | How | Single-SR↑ | Composite-SR↑ | SR_{2|1}↑ | Premature↓ | Overrun↓ | Hit↑ "
             "| Episodes |", "|---|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        how = "—" if e.how is None else ("ON" if e.how else "OFF")
        lines.append(f"| {e.export} | {_SWITCHING_LABEL.get(e.switching, e.switching)} | {how} | "
                     + " | ".join(_cell(e, m, bests[m]) for m in E2_METRICS) + f" | {e.n_episodes} |")
    return "\n".join(lines + _when_x_how_lines(entries)) + "\n"


def _when_x_how_lines(entries: Sequence[E2Entry]) -> list[str]:
    """The When x How table (paper Table 2), when each How variant has exactly one export (none otherwise)."""
    exports_by_how: dict[bool, set[str]] = {}
    for e in entries:
        if e.switching in _SWITCHING_ORDER and e.how is not None:
            exports_by_how.setdefault(e.how, set()).add(e.export)
    # one export per How variant, or the rows could not say whose they are
    if set(exports_by_how) != {True, False} or not all(len(v) == 1 for v in exports_by_how.values()):
        return []
    rows = sorted((e for e in entries if e.switching in _SWITCHING_ORDER and e.how is not None),
                  key=lambda e: (_SWITCHING_ORDER[e.switching], e.how))
    cols = ("composite_sr", "sr2_given_1", "premature", "overrun")
    b = {m: _best(rows, m, min if m in _LOWER_BETTER else max) for m in cols}
    lines = ["", "When (Switching) x How (Conditioning), E2 composite execution:", "",
             "| Switching | How | Composite-SR↑ | SR_{2|1}↑ | Premature↓ | Overrun↓ |",
             "|---|---|---|---|---|---|"]
    for e in rows:
        lines.append(f"| {_SWITCHING_LABEL[e.switching]} | {'ON' if e.how else 'OFF'} | "
                     + " | ".join(_cell(e, m, b[m]) for m in cols) + " |")
    return lines
