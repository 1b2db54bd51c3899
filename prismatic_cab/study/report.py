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
from pathlib import Path

from prismatic_cab.eval.core.switching import BPT_READOUTS
from prismatic_cab.study.presets import BPT_METHODS, METHODS
from prismatic_cab.training.curves import plot_runs, read_metrics
from prismatic_cab.util.io import atomic_write_text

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


def scripted_overrun(results: dict) -> dict[str, dict]:
    """Per export: Overrun (value, CI) under FS and CD with scripted control, and whether CD cuts it; with CD's
    Premature and both Composite-SRs beside it (an Overrun cut by switching too early is not a better switch)."""
    rows: dict[str, dict] = {}
    for e in results["entries"]:
        cells = {m: (e.get(m), e.get("ci", {}).get(m)) for m in ("overrun", "premature", "composite_sr")}
        rows.setdefault(e["export"], {})[e["switching"]] = cells
    return {m: {"cd": r["cd"]["overrun"], "fs": r["fs"]["overrun"], "cd_premature": r["cd"]["premature"],
                "cd_composite_sr": r["cd"]["composite_sr"], "fs_composite_sr": r["fs"]["composite_sr"],
                "verdict": better(r["cd"]["overrun"], r["fs"]["overrun"], lower_is_better=True)}
            for m, r in rows.items() if "fs" in r and "cd" in r}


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


def position_split(record: dict) -> tuple[float | None, float | None]:
    """BPT loss at chunk position 0 (read at START) and the mean over positions >= 1 (after a BPT token)."""
    pos = sorted(int(k[len("bpt_loss_pos"):]) for k in record if k.startswith("bpt_loss_pos"))
    if not pos:
        return None, None
    later = [record[f"bpt_loss_pos{i}"] for i in pos if i > 0]
    return record.get("bpt_loss_pos0"), (sum(later) / len(later) if later else None)


def train_stats(metrics: str | Path) -> dict:
    """From a run's metrics.jsonl (robust to resumes): samples/s (median over log intervals), the summed
    step time in seconds (the training loop's own clock, without start-up), and the last record."""
    history = read_metrics(metrics)
    rows = history.train
    if not rows:
        return {"samples_per_s": None, "train_seconds": None, "last": {}, "last_dev": history.dev[-1] if history.dev
                else {}}
    rates = sorted(r["samples_per_s"] for r in rows if "samples_per_s" in r)
    seconds, prev = 0.0, 0
    for r in rows:
        seconds += r.get("step_time_s", 0.0) * (r["step"] - prev)
        prev = r["step"]
    return {"samples_per_s": rates[len(rates) // 2] if rates else None, "train_seconds": seconds, "last": rows[-1],
            "last_dev": history.dev[-1] if history.dev else {}}


def training_curves(runs: dict[str, dict], path: Path) -> None:
    """Loss and BPT loss by step per method; BPT loss at position 0 vs later positions for the BPT methods."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for name, run in runs.items():
        rows = read_metrics(run["metrics"]).train
        steps = [r["step"] for r in rows]
        axes[0].plot(steps, [r["loss"] for r in rows], label=name)
        head = "loss_bpt" if rows and "loss_bpt" in rows[0] else "loss_completion"
        if rows and head in rows[0]:
            axes[1].plot(steps, [r[head] for r in rows], label=name)
        if rows and "loss_bpt" in rows[0]:
            split = [position_split(r) for r in rows]
            axes[2].plot(steps, [a for a, _ in split], label=f"{name} pos 0")
            axes[2].plot(steps, [b for _, b in split], "--", label=f"{name} pos 1-5")
    for ax, title in zip(axes, ("training loss (all parts)", "completion-head loss", "BPT loss by chunk position")):
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _e2_rows(results: dict, cols: tuple[str, ...]) -> list[str]:
    rows = []
    for e in results["entries"]:
        ci = e.get("ci", {})
        rows.append(f"| {e['export']} | {'ON' if e.get('how') else 'OFF'} | {e['switching'].upper()} | "
                    + " | ".join(_ci(e.get(k), ci.get(k)) for k in cols) + f" | {e.get('n_episodes')} |")
    return rows


def selection_section(choice: dict) -> list[str]:
    L = ["## Setting selection (select stage: the sweep method on two dev-split banks)", "",
         f"Chosen: **{choice['setting']}** (`{' '.join(choice['overrides'])}`), by {choice['by']}.",
         f"Selection bank 2: always-fire F1 {_pct(choice.get('always_fire_f1'))}, in-window step base rate "
         f"{_num(choice.get('base_rate'), 3)} (the AP of a constant score).", "",
         "| setting | step AP | step AUROC | one-shot F1 | F1 | calibration-bank F1 | samples/s | training loop s |",
         "|---|---|---|---|---|---|---|---|"]
    for name, row in choice["f1"].items():
        t = train_stats(choice["training"][name]["metrics"])
        L.append(f"| {name} | {_num(row.get('step_ap'), 3)} | {_num(row.get('step_auroc'), 3)} | "
                 f"{_ci(row.get('oneshot_f1'), row.get('oneshot_f1_ci'))} | {_ci(row['f1'], row['ci'])} | "
                 f"{_pct(row.get('dev_f1'))} | {_num(t['samples_per_s'])} | {_num(t['train_seconds'])} |")
    return L + [""]


def _num(x, digits: int = 1) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def training_section(train: dict) -> list[str]:
    L = ["## Training (the six methods, same data, steps and seed; curves: [training_curves.png](training_curves.png))",
         "", "BPT loss by chunk position: position 0 is read at START (frames and instruction only); with How-ON, "
         "positions 1-5 also see the teacher-forced BPT token of the step before. Samples/s: median over log "
         "intervals; training loop "
         "s: the loop's own step times summed (start-up excluded). Dev: the held-out pass at the last step "
         "(curves: [dev_curves.png](dev_curves.png), when the trainings had one).", "",
         "| method | steps | training loop s | samples/s | final loss | completion-head loss | BPT acc "
         "| BPT loss pos 0 | BPT loss pos 1-5 | dev loss | dev window AUROC |", "|---" * 11 + "|"]
    for m in METHODS:
        t = train_stats(train[m]["metrics"])
        last = t["last"]
        p0, later = position_split(last)
        L.append(f"| {m} | {last.get('step')} | {_num(t['train_seconds'])} | {_num(t['samples_per_s'])} | "
                 f"{_num(last.get('loss'), 3)} | {_num(last.get('loss_bpt', last.get('loss_completion')), 3)} | "
                 f"{_num(last.get('bpt_accuracy'), 3)} | {_num(p0, 3)} | "
                 f"{_num(later, 3)} | {_num(t['last_dev'].get('dev_loss'), 3)} | "
                 f"{_num(t['last_dev'].get('dev_window_auroc'), 3)} |")
    return L + [""]


def ablation_section(out: Path, p) -> list[str]:
    """The paper's ablations (ii) K and (iii) jitter and the scheduled-sampling row: E1 and E2 with 95% CIs."""
    from prismatic_cab.study.ablations import MAIN_ROW

    e1 = _load(out / "ablations" / "e1" / "eval" / "results.json")
    e2 = {MAIN_ROW: next((e for e in _load(out / "e2" / "results.json")["entries"]
                          if e["export"] == "cab" and e["switching"] == "cd"), None)}
    for row, _ in p.ablations:
        e2[row] = next(iter(_load(out / "ablations" / "e2" / row / "results.json")["entries"]), None)

    def cells(row: str) -> str:
        k = f"{row}/full"
        e = e2.get(row) or {}
        return (f"{_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(e1, k, 'false_completion'))} | "
                f"{_ci(e.get('composite_sr'), e.get('ci', {}).get('composite_sr'))} | "
                f"{_ci(e.get('sr2_given_1'), e.get('ci', {}).get('sr2_given_1'))} |")
    overrides = {row: " ".join(args) for row, args in p.ablations}
    L = ["## Ablations (the `cab` method retrained per row; E1 test bank, E2 composites under CD)", "",
         "Rows are paired on the same banks and E2 seeds; `main` is the study's `cab` run (K = 20, a = 0, "
         "scheduled sampling off). Jittered rows train on t* + eps and are evaluated with the clean t*.", "",
         "| row | overrides | E1 F1 | E1 False Completion | E2 Composite-SR | SR_{2|1} |", "|---|---|---|---|---|---|"]
    L += [f"| {row} | {'K = 20, a = 0' if row == MAIN_ROW else overrides[row]} | " + cells(row)
          for row in [MAIN_ROW, *overrides]]
    return L + [""]


def wall_clock(stages: dict[str, dict]) -> str:
    """First stage's start to the last stage's finish (UTC marker times), or why it is not known."""
    from datetime import datetime

    missing = [k for k, s in stages.items() if s.get("started_at") is None or s.get("finished_at") is None]
    if not stages or missing:
        return f"not known (no start/finish time recorded for {', '.join(missing) or 'any stage'})"
    parse = lambda t: datetime.strptime(t, "%Y-%m-%dT%H:%M:%SZ")  # noqa: E731
    first = min(parse(s["started_at"]) for s in stages.values())
    last = max(parse(s["finished_at"]) for s in stages.values())
    return (f"{(last - first).total_seconds() / 60:.1f} min from the first stage's start to the last one's finish "
            "(includes any pause between invocations of a resumed run)")


def write_report(out: Path, command: str, commit: str, stages: dict[str, dict], preset=None) -> dict:
    e1, e2 = _load(out / "e1" / "results.json"), _load(out / "e2" / "results.json")
    controls = _load(out / "e1_controls" / "eval" / "results.json")
    status = learned(controls)
    verdicts = claims(e1, e2)
    groups = e1.get("groups", [])
    L = [f"# Testbed study ({out.name})", "",
         f"- command: `{command}`", f"- git commit: `{commit}`",
         "- configuration: [study_config.json](study_config.json)",
         f"- stage seconds summed: {sum(s['seconds'] for s in stages.values()):.1f} s (stages overlap; see the "
         "start and finish times below)", f"- wall clock: {wall_clock(stages)}", "",
         "## Wall time per stage", "",
         "Stages run side by side where their inputs allow (2 cores); seconds are the stage's last invocation "
         "(a stage resumed after a stop counts only its last part; the trainings' own loop times are in the "
         "training table).", "", "| stage | started (UTC) | finished (UTC) | seconds | this run |",
         "|---|---|---|---|---|"]
    L += [f"| {k} | {s.get('started_at', 'n/a')} | {s.get('finished_at', 'n/a')} | {s['seconds']:.1f} | "
          f"{'skipped (done marker)' if s.get('skipped') else 'ran'} |" for k, s in stages.items()]
    L += ["", *selection_section(stages["select"]["summary"])]
    train = {m: stages["train"]["summary"][m] for m in METHODS}
    training_curves(train, out / "training_curves.png")
    if any(read_metrics(r["metrics"]).dev for r in train.values()):
        plot_runs({m: Path(r["metrics"]).parent for m, r in train.items()}, out / "dev_curves.png", "minutes",
                  "the six methods: training and held-out dev curves")
    L += training_section(train)
    L += ["## Bank event rates per group", "", "| split | " + " | ".join(groups) + " |",
          "|---|" + "---|" * len(groups)]
    for split, b in stages["banks"]["summary"].items():
        rates = b["event_rate_per_group"]
        L.append(f"| {split} ({b['episodes']} episodes) | " + " | ".join(
            f"{rates[g]['events']}/{rates[g]['episodes']} ({_pct(rates[g]['event_rate'])}%)" if g in rates else "-"
            for g in groups) + " |")
    L += ["", "## E1 (Table 1): six methods, test bank, 95% hierarchical-bootstrap CIs (percent)", "",
          f"Always-fire F1 on this bank: {_pct(e1.get('always_fire_f1'))} (2E / (2E + N): the paper's F1 floor). "
          "One-shot F1 reads each episode's first trigger only (Premature: first trigger before t* - 20, of the "
          "events); step AUROC / AP rank the raw per-step score (AP of a constant = the in-window base rate).", "",
          "| method | F1 | False Completion | group F1 (" + "/".join(groups) + ") | R_worst | one-shot F1 | Premature "
          "| step AUROC | step AP | vs controls |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for m in METHODS:
        k = method_key(e1, m)
        test = e1["methods"][k]["test"]
        gf1, oneshot = test.get("group_f1", {}), test.get("oneshot", {})
        oneshot_ci = e1["methods"][k]["ci"].get("oneshot_f1")
        L.append(f"| {k} | {_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(e1, k, 'false_completion'))} | "
                 + "/".join(_pct(gf1.get(g)) for g in groups)
                 + f" | {_ci(*_metric(e1, k, 'r_worst'))} | {_ci(oneshot.get('f1'), oneshot_ci)}"
                 f" | {oneshot.get('premature', 'n/a')}/{test['tp'] + test['fn']} | {_num(test.get('step_auroc'), 3)}"
                 f" | {_num(test.get('step_ap'), 3)} | {status.get(k, {}).get('status', 'n/a')} |")
    L += ["", "## Readout ablation (the `cab` export)", "", "| readout | F1 | False Completion | R_worst |",
          "|---|---|---|---|"]
    for r in BPT_READOUTS:
        k = method_key(e1, "cab", r)
        L.append(f"| {k} | {_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(e1, k, 'false_completion'))} | "
                 f"{_ci(*_metric(e1, k, 'r_worst'))} |")
    pos0 = _load(out / "e1_position0" / "results.json")
    L += ["", "## Detection at chunk position 0 (BPT methods; the position-0 readout held over each stride-4 chunk)",
          "", "| method | F1, deployed stream | F1, position 0 | False Completion, deployed "
          "| False Completion, pos 0 |",
          "|---|---|---|---|---|"]
    for m in BPT_METHODS:
        k = method_key(e1, m)
        L.append(f"| {k} | {_ci(*_metric(e1, k, 'f1'))} | {_ci(*_metric(pos0, k, 'f1'))} | "
                 f"{_ci(*_metric(e1, k, 'false_completion'))} | {_ci(*_metric(pos0, k, 'false_completion'))} |")
    L += ["", "Full E1 table as written by evaluate.py: [e1/table.md](e1/table.md).", "",
          "## Controls (E1 from score files: constant score, each method's scores shuffled across episodes)", "",
          "| method | F1 | constant F1 | shuffled F1 | status |", "|---|---|---|---|---|"]
    for k, row in status.items():
        L.append(f"| {k} | {_ci(*row['f1'])} | {_ci(*row['constant'])} | {_ci(*row['shuffled'])} | {row['status']} |")
    L += ["", "## E2 (Table 2): When x How on composites, learned control", "",
          "| export | How | switching | Composite-SR | SR_{2|1} | Premature | Overrun | episodes |",
          "|---|---|---|---|---|---|---|---|"]
    L += _e2_rows(e2, ("composite_sr", "sr2_given_1", "premature", "overrun"))
    L += ["", "E2 table as written by evaluate.py: [e2/table.md](e2/table.md).", "",
          f"## E2 Single-SR, learned control, {stages['e2_single']['summary'].get('tasks')} single tasks", "",
          "| export | How | switching | Single-SR | episodes |", "|---|---|---|---|---|"]
    L += _e2_rows(_load(out / "e2_single" / "results.json"), ("single_sr",))
    L += ["", "Per-task episodes: [e2_single/episodes.jsonl](e2_single/episodes.jsonl).", "",
          "## E2 with scripted control (beyond the paper: the expert acts, each method's wrapper switches)", "",
          "Under FS nothing reads the scores: the FS rows are the same expert episodes for every method.", "",
          "| export | How | switching | Composite-SR | Premature | Overrun | Hit-in-window | episodes |",
          "|---|---|---|---|---|---|---|---|"]
    L += _e2_rows(_load(out / "e2_scripted" / "results.json"), ("composite_sr", "premature", "overrun", "hit"))
    if preset is not None and preset.ablations:
        L += ["", *ablation_section(out, preset)]
    L += ["", "## Audit (the `cab` export, `cab/full` rule on the test bank)", ""]
    plots = sorted(p.name for p in (out / "audit").glob("audit_*.png"))
    cases = stages["audit"]["summary"].get("cases", {})
    for case, episode in cases.items():
        name = f"audit_{episode.replace('/', '_')}.png" if episode else None
        L.append(f"- {case.replace('_', ' ')}: " + (f"[{episode}](audit/{name})" if name else
                                                    "no such test episode under the frozen rule"))
    L += ["- reliability: [audit/reliability.png](audit/reliability.png) ([json](audit/reliability.json))", "",
          "## Claims (judged from the CIs: overlap = inconclusive)", ""]
    L += [f"- {c['claim']}: **{c['verdict']}** ({c['numbers']})" for c in verdicts]
    scripted = scripted_overrun(_load(out / "e2_scripted" / "results.json"))
    L += ["", "Claim (c) again under scripted control (the expert acts, so Overrun measures the switch alone; beyond "
          "the paper, same rule):", ""]
    L += [f"  - {m}: CD {_ci(*row['cd'])} vs FS {_ci(*row['fs'])}: **{row['verdict']}** (CD Premature "
          f"{_ci(*row['cd_premature'])}; Composite-SR CD {_ci(*row['cd_composite_sr'])} vs FS "
          f"{_ci(*row['fs_composite_sr'])})" for m, row in scripted.items()]
    L.append("")
    text = "\n".join(L)
    atomic_write_text(out / "report.md", text)
    return {"report": str(out / "report.md"), "claims": {c["claim"]: c["verdict"] for c in verdicts},
            "not_learned": [k for k, r in status.items() if r["status"] == "not learned"], "plots": plots}


def publish(out: Path, dest: Path) -> list[Path]:
    """Copy ``out/report.md`` to ``dest`` (e.g. docs/results/testbed.md) with every file it links to (plots,
    tables, the configuration) under ``dest``'s stem folder, links rewritten; the copied paths."""
    import re
    import shutil

    text = (out / "report.md").read_text()
    folder = dest.with_suffix("")
    links = sorted(set(re.findall(r"\]\(([^)#:]+)\)", text)))
    copied = []
    for link in links:
        src = out / link
        if not src.is_file():
            raise FileNotFoundError(f"publish: {out / 'report.md'} links {link}, which does not exist")
        target = folder / link
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, target)
        copied.append(target)
    text = re.sub(r"\]\(([^)#:]+)\)", lambda m: f"]({folder.name}/{m.group(1)})", text)
    atomic_write_text(dest, text)
    return copied
