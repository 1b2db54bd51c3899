"""``DIR/report.md`` of the testbed study, computed only from the stages' results files and done-markers.

Why a separate module: the four claims of issue 11 are judged mechanically from the numbers and their
95% CIs, so the verdicts cannot drift from the tables: a claim "holds" when the CIs separate in its
favour, "does not hold" when they separate against it, and is "inconclusive" when they overlap (or a
number is missing, e.g. no composite episode got to its first switch). The controls (a constant score,
each method's scores shuffled across episodes) mark a method "not learned" unless its test F1 CI lies
above both controls' CIs.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from prismatic_cab.study.presets import BPT_METHODS, E1_READOUTS, METHODS

HOLDS, FAILS, OPEN = "holds", "does not hold", "inconclusive"


def _load(path: Path) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"report: {path} is missing (did its stage finish?)")
    return json.loads(path.read_text())


def method_key(results: dict, method: str, readout: str = "full") -> str:
    """E1 row name of a method: BPT exports get one row per readout (``cab/full``), baselines their name."""
    for key in (f"{method}/{readout}", method):
        if key in results["methods"]:
            return key
    raise KeyError(f"report: E1 results have no row for method {method!r} (rows: {sorted(results['methods'])})")


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def _ci(value, ci) -> str:
    if value is None:
        return "n/a"
    if not ci or ci[0] is None:
        return _pct(value)
    return f"{_pct(value)} [{_pct(ci[0])}, {_pct(ci[1])}]"


def better(a: tuple, b: tuple, lower_is_better: bool) -> str:
    """Is a better than b? Each is (value, [lo, hi]); separated CIs decide, overlap is inconclusive."""
    (va, ca), (vb, cb) = a, b
    if va is None or vb is None or not ca or not cb or None in (*ca, *cb):
        return OPEN
    if lower_is_better:
        return HOLDS if ca[1] < cb[0] else FAILS if cb[1] < ca[0] else OPEN
    return HOLDS if ca[0] > cb[1] else FAILS if cb[0] > ca[1] else OPEN


def _all(verdicts: list[str]) -> str:
    if verdicts and all(v == HOLDS for v in verdicts):
        return HOLDS
    return FAILS if FAILS in verdicts else OPEN


def _metric(e1: dict, key: str, metric: str) -> tuple:
    row = e1["methods"][key]
    return row["test"].get(metric), row.get("ci", {}).get(metric)


def claims(e1: dict, e2: dict) -> list[dict]:
    out = []
    when = method_key(e1, "cab_when")
    others = [method_key(e1, m) for m in METHODS if m != "cab_when"]
    vs = [better(_metric(e1, when, "r_worst"), _metric(e1, k, "r_worst"), lower_is_better=True) for k in others]
    out.append({"claim": "(a) CaB-When has the lowest R_worst of the six", "verdict": _all(vs),
                "numbers": "; ".join(f"{k} {_ci(*_metric(e1, k, 'r_worst'))}" for k in [when, *others])})
    full, ablated = method_key(e1, "cab", "full"), [method_key(e1, "cab", r) for r in ("before", "after")]
    vs = [better(_metric(e1, full, "f1"), _metric(e1, k, "f1"), lower_is_better=False) for k in ablated]
    out.append({"claim": "(b) the full kernel beats before-only and after-only on E1 F1", "verdict": _all(vs),
                "numbers": "; ".join(f"{k} {_ci(*_metric(e1, k, 'f1'))}" for k in [full, *ablated])})
    entries = {(e["export"], e["switching"]): e for e in e2["entries"]}

    def e2m(export, switching, metric):
        e = entries.get((export, switching))
        return (None, None) if e is None else (e.get(metric), e.get("ci", {}).get(metric))
    vs = [better(e2m(m, "cd", "overrun"), e2m(m, "fs", "overrun"), lower_is_better=True) for m in BPT_METHODS]
    out.append({"claim": "(c) CD cuts Overrun against FS", "verdict": _all(vs),
                "numbers": "; ".join(f"{m} {s.upper()} {_ci(*e2m(m, s, 'overrun'))}" for m in BPT_METHODS
                                     for s in ("fs", "cd"))})
    vs = []
    for s in ("fs", "cd"):   # ">=": holds when How-ON is separated above, fails when separated below
        v = better(e2m("cab", s, "composite_sr"), e2m("cab_when", s, "composite_sr"), lower_is_better=False)
        vs.append(v)
    out.append({"claim": "(d) How-ON >= How-OFF on Composite-SR", "verdict": _all(vs),
                "numbers": "; ".join(f"{m} {s.upper()} {_ci(*e2m(m, s, 'composite_sr'))}" for s in ("fs", "cd")
                                     for m in ("cab", "cab_when"))})
    return out


def learned(controls: dict) -> dict[str, dict]:
    """Per method row: its test F1, the two controls', and "learned" / "not learned"."""
    rows = {}
    const = _metric(controls, "control/constant", "f1")
    for key in controls["methods"]:
        if key.endswith("/shuffled") or key == "control/constant":
            continue
        own = _metric(controls, key, "f1")
        shuffled = _metric(controls, f"{key}/shuffled", "f1")
        beats = [better(own, const, False), better(own, shuffled, False)]
        rows[key] = {"f1": own, "constant": const, "shuffled": shuffled,
                     "status": "learned" if all(b == HOLDS for b in beats) else "not learned"}
    return rows


def write_report(out: Path, command: str, commit: str, stages: dict[str, dict]) -> dict:
    e1, e2 = _load(out / "e1" / "results.json"), _load(out / "e2" / "results.json")
    controls = _load(out / "e1_controls" / "eval" / "results.json")
    status = learned(controls)
    verdicts = claims(e1, e2)
    groups = e1.get("groups", [])
    L = [f"# Testbed study ({out.name})", "",
         f"- command: `{command}`", f"- git commit: `{commit}`",
         "- configuration: [study_config.json](study_config.json)",
         f"- total wall time of the stages: {sum(s['seconds'] for s in stages.values()):.1f} s", "",
         "## Wall time per stage", "", "| stage | seconds (when run) | this run |", "|---|---|---|"]
    L += [f"| {k} | {s['seconds']:.1f} | {'skipped (done marker)' if s.get('skipped') else 'ran'} |"
          for k, s in stages.items()]
    L += ["", "## Bank event rates per group", "", "| split | " + " | ".join(groups) + " |",
          "|---|" + "---|" * len(groups)]
    for split, b in stages["banks"]["summary"].items():
        rates = b["event_rate_per_group"]
        L.append(f"| {split} ({b['episodes']} episodes) | " + " | ".join(
            f"{rates[g]['events']}/{rates[g]['episodes']} ({_pct(rates[g]['event_rate'])}%)" if g in rates else "-"
            for g in groups) + " |")
    L += ["", "## E1 (Table 1): six methods, test bank, 95% hierarchical-bootstrap CIs (percent)", "",
          "| method | F1 | False Completion | group F1 (" + "/".join(groups) + ") | R_worst | vs controls |",
          "|---|---|---|---|---|---|"]
    for m in METHODS:
        k = method_key(e1, m)
        gf1 = e1["methods"][k]["test"].get("group_f1", {})
        L.append(f"| {k} | {_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(e1, k, 'false_completion'))} | "
                 + "/".join(_pct(gf1.get(g)) for g in groups)
                 + f" | {_ci(*_metric(e1, k, 'r_worst'))} | {status.get(k, {}).get('status', 'n/a')} |")
    L += ["", "## Readout ablation (the `cab` export)", "", "| readout | F1 | False Completion | R_worst |",
          "|---|---|---|---|"]
    for r in E1_READOUTS:
        k = method_key(e1, "cab", r)
        L.append(f"| {k} | {_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(e1, k, 'false_completion'))} | "
                 f"{_ci(*_metric(e1, k, 'r_worst'))} |")
    L += ["", "Full E1 table as written by evaluate.py: [e1/table.md](e1/table.md).", "",
          "## Controls (E1 from score files: constant score, each method's scores shuffled across episodes)", "",
          "| method | F1 | constant F1 | shuffled F1 | status |", "|---|---|---|---|---|"]
    for k, row in status.items():
        L.append(f"| {k} | {_ci(*row['f1'])} | {_ci(*row['constant'])} | {_ci(*row['shuffled'])} | {row['status']} |")
    L += ["", "## E2 (Table 2): When x How on composites, learned control", "",
          "| export | How | switching | Composite-SR | SR_{2|1} | Premature | Overrun | episodes |",
          "|---|---|---|---|---|---|---|---|"]
    for e in e2["entries"]:
        ci = e.get("ci", {})
        L.append(f"| {e['export']} | {'ON' if e.get('how') else 'OFF'} | {e['switching'].upper()} | "
                 + " | ".join(_ci(e.get(k), ci.get(k)) for k in ("composite_sr", "sr2_given_1", "premature",
                                                                  "overrun")) + f" | {e.get('n_episodes')} |")
    L += ["", "E2 table as written by evaluate.py: [e2/table.md](e2/table.md).", "", "## Audit (the `cab` export)", ""]
    plots = sorted(p.name for p in (out / "audit").glob("audit_*.png"))
    L += [f"- [{name}](audit/{name})" for name in plots]
    L += ["- reliability: [audit/reliability.png](audit/reliability.png) ([json](audit/reliability.json))", "",
          "## Claims (judged from the CIs: overlap = inconclusive)", ""]
    L += [f"- {c['claim']}: **{c['verdict']}** ({c['numbers']})" for c in verdicts]
    L.append("")
    text = "\n".join(L)
    tmp = out / "report.md.tmp"
    tmp.write_text(text)
    os.replace(tmp, out / "report.md")
    return {"report": str(out / "report.md"), "claims": {c["claim"]: c["verdict"] for c in verdicts},
            "not_learned": [k for k, r in status.items() if r["status"] == "not learned"], "plots": plots}
