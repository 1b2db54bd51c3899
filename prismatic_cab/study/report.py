"""``DIR/report.md`` of the testbed study, computed only from the stages' results files and done-markers.

Why computed: every number, verdict and target reading comes from those files, so the report cannot drift from
the tables. The claims and their verdict rule are ``study.claims``; a method row is "learned" only if its paired
F1 difference against both controls (constant score, its own scores shuffled across episodes) has a CI above 0
(``study.versus_controls``); issue 18's goals are read off in ``study.targets``.
"""

from __future__ import annotations

import json
from pathlib import Path

from prismatic_cab.eval.closed_loop.e2_types import E2Entry, E2Results
from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.e1 import diff_cell
from prismatic_cab.eval.core.metrics import fc_to_beat_always_fire
from prismatic_cab.eval.core.results import E1Results, MethodId
from prismatic_cab.eval.core.scores_io import read_scores
from prismatic_cab.eval.core.switching import BPT_READOUTS
from prismatic_cab.eval.detection.bank import Bank
from prismatic_cab.study.bank_mixture import (
    behaviour_deal,
    e1_by_kind,
    e1_by_kind_section,
    event_share,
    mixture_section,
)
from prismatic_cab.study.claims import claims, e1_cell, e1_comparisons, method_key, pct, scripted_overrun, with_ci
from prismatic_cab.study.levers import levers_section, load_levers
from prismatic_cab.study.presets import BPT_METHODS, METHODS
from prismatic_cab.study.raw_files import raw_files_section
from prismatic_cab.study.runner import StageRecord
from prismatic_cab.study.stages import SelectionChoice, TrainRun
from prismatic_cab.study.summaries import AuditSummary, BankSplit, SingleSRSummary, banks_from_json
from prismatic_cab.study.targets import target_rows, targets_section
from prismatic_cab.study.versus_controls import paired_against, versus_controls
from prismatic_cab.training.curves import plot_runs, read_metrics
from prismatic_cab.util.io import atomic_write_text


def _load(path: Path) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"report: {path} is missing (did its stage finish?)")
    return json.loads(path.read_text())


def _load_e1(path: Path) -> E1Results:
    return E1Results.from_json(_load(path), str(path))


def _load_e2(path: Path) -> E2Results:
    return E2Results.from_json(_load(path), str(path))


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


def training_curves(runs: dict[str, TrainRun], path: Path) -> None:
    """Loss and BPT loss by step per method; BPT loss at position 0 vs later positions for the BPT methods."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for name, run in runs.items():
        rows = read_metrics(run.metrics).train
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


def _e2_rows(results: E2Results, cols: tuple[str, ...]) -> list[str]:
    rows = []
    for e in results.entries:
        rows.append(f"| {e.export} | {'ON' if e.how else 'OFF'} | {e.switching.upper()} | "
                    + " | ".join(with_ci(*e.cell(k)) for k in cols) + f" | {e.n_episodes} |")
    return rows


def selection_section(choice: SelectionChoice) -> list[str]:
    first = next(iter(choice.f1), choice.setting)
    L = ["## Setting selection (select stage: the sweep method on two dev-split banks)", "",
         f"Chosen: **{choice.setting}** (`{' '.join(choice.overrides)}`), by {choice.by}.",
         f"Selection bank 2: always-fire F1 {pct(choice.always_fire_f1)}, in-window step base rate "
         f"{_num(choice.base_rate, 3)} (the AP of a constant score).", "",
         f"| setting | step AP | ΔAP vs {first} (paired, x100) | step AUROC | one-shot F1 | F1 | calibration-bank F1 "
         "| samples/s | training loop s |",
         "|---|---|---|---|---|---|---|---|---|"]
    for name, row in choice.f1.items():
        t = train_stats(TrainRun.from_json(choice.training[name], f"select: training.{name}").metrics)
        L.append(f"| {name} | {_num(row.step_ap, 3)} | {_ap_diff(row.step_ap_minus_first)} | "
                 f"{_num(row.step_auroc, 3)} | {with_ci(row.oneshot_f1, row.oneshot_f1_ci)} | "
                 f"{with_ci(row.f1, row.ci)} | {pct(row.dev_f1)} | {_num(t['samples_per_s'])} | "
                 f"{_num(t['train_seconds'])} |")
    return L + ["", selection_verdict(choice, first), ""]


def selection_verdict(choice: SelectionChoice, first: str) -> str:
    """Whether the bank decides the pick: the paired AP difference of the chosen setting to the first one."""
    if choice.setting == first:
        others = [n for n, row in choice.f1.items() if n != first]
        decided = [n for n in others if choice.f1[n].decided_against_first()]
        if not others:
            return "One setting: nothing to decide."
        if len(decided) == len(others):
            return f"Decided: every other setting's paired AP difference to {first} has its CI below 0."
        return (f"Not decided against {', '.join(n for n in others if n not in decided)}: the paired AP "
                "difference's CI holds 0, so the pick is the point value (a tie at this bank's size).")
    verdict = choice.f1[choice.setting].decided_against_first()
    if verdict:
        return f"Decided: {choice.setting}'s paired AP difference to {first} has its CI above 0."
    return (f"Not decided: {choice.setting}'s paired AP difference to {first} has a CI that holds 0 "
            f"({_ap_diff(choice.f1[choice.setting].step_ap_minus_first)}), so the pick is the point value "
            "(a tie at this bank's size; a larger selection bank would decide it).")


def _ap_diff(d: dict | None) -> str:
    return "ref" if d is None else diff_cell(d)


def _num(x, digits: int = 1) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def training_section(train: dict[str, TrainRun]) -> list[str]:
    L = ["## Training (the six methods, same data, steps and seed; curves: [training_curves.png](training_curves.png))",
         "", "BPT loss by chunk position: position 0 is read at START (frames and instruction only); with How-ON, "
         "positions 1-5 also see the teacher-forced BPT token of the step before. Samples/s: median over log "
         "intervals; training loop "
         "s: the loop's own step times summed (start-up excluded). Dev: the held-out pass at the last step "
         "(curves: [dev_curves.png](dev_curves.png), when the trainings had one).", "",
         "| method | steps | training loop s | samples/s | final loss | completion-head loss | BPT acc "
         "| BPT loss pos 0 | BPT loss pos 1-5 | dev loss | dev window AUROC |", "|---" * 11 + "|"]
    for m in METHODS:
        t = train_stats(train[m].metrics)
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

    e1 = _load_e1(out / "ablations" / "e1" / "eval" / "results.json")
    e2: dict[str, E2Entry | None] = {MAIN_ROW: _load_e2(out / "e2" / "results.json").entry("cab", "cd")}
    for row, _ in p.ablations:
        e2[row] = next(iter(_load_e2(out / "ablations" / "e2" / row / "results.json").entries), None)

    def cells(row: str) -> str:
        k, e = MethodId(row, "full"), e2.get(row)
        composite, sr2 = (e.cell("composite_sr"), e.cell("sr2_given_1")) if e else ((None, None), (None, None))
        return (f"{with_ci(*e1_cell(e1, k, 'f1'))} | {with_ci(*e1_cell(e1, k, 'false_completion'))} | "
                f"{with_ci(*composite)} | {with_ci(*sr2)} |")
    overrides = {row: " ".join(args) for row, args in p.ablations}
    main = " ".join(("K = 20, a = 0", *p.train_extra_of("cab")))
    L = ["## Ablations (the `cab` method retrained per row; E1 test bank, E2 composites under CD)", "",
         f"Rows are paired on the same banks and E2 seeds; `main` is the study's `cab` run ({main}); every row "
         "also trains with the main run's own overrides, its own coming after them. Jittered rows train on "
         "t* + eps and are evaluated with the clean t*.", "",
         "| row | overrides | E1 F1 | E1 False Completion | E2 Composite-SR | SR_{2|1} |", "|---|---|---|---|---|---|"]
    L += [f"| {row} | {main if row == MAIN_ROW else overrides[row]} | " + cells(row)
          for row in [MAIN_ROW, *overrides]]
    return L + [""]


def wall_clock(stages: dict[str, StageRecord]) -> str:
    """First stage's start to the last stage's finish (UTC marker times), or why it is not known."""
    from datetime import datetime

    missing = [k for k, s in stages.items() if s.started_at is None or s.finished_at is None]
    if not stages or missing:
        return f"not known (no start/finish time recorded for {', '.join(missing) or 'any stage'})"
    parse = lambda t: datetime.strptime(t, "%Y-%m-%dT%H:%M:%SZ")  # noqa: E731
    first = min(parse(s.started_at) for s in stages.values())
    last = max(parse(s.finished_at) for s in stages.values())
    return (f"{(last - first).total_seconds() / 60:.1f} min from the first stage's start to the last one's finish "
            "(includes any pause between invocations of a resumed run)")


def _header(out: Path, command: str, commit: str, stages: dict[str, StageRecord]) -> list[str]:
    """Title, provenance and the wall time per stage."""
    L = [f"# Testbed study ({out.name})", "",
         f"- command: `{command}`", f"- git commit: `{commit}` (this report's)",
         *invocation_lines(out),
         "- configuration: [study_config.json](study_config.json)",
         f"- stage seconds summed: {sum(s.seconds for s in stages.values()):.1f} s (stages overlap; see the "
         "start and finish times below)", f"- wall clock: {wall_clock(stages)}", "",
         "## Wall time per stage", "",
         "Stages run side by side where their inputs allow (2 cores); seconds are the stage's last invocation "
         "(a stage resumed after a stop counts only its last part; the trainings' own loop times are in the "
         "training table).", "", "| stage | started (UTC) | finished (UTC) | seconds | this run |",
         "|---|---|---|---|---|"]
    return L + [f"| {k} | {_or_na(s.started_at)} | {_or_na(s.finished_at)} | {s.seconds:.1f} | "
                f"{'skipped (done marker)' if s.skipped else 'ran'} |" for k, s in stages.items()]


def invocation_lines(out: Path) -> list[str]:
    """Every ``run_study.py`` call on ``out`` (``study_config.json``), so each stage's commit can be read off: a
    stage ran in the last call that started before it (the wall-time table has its start)."""
    path = out / "study_config.json"
    calls = json.loads(path.read_text())["invocations"] if path.exists() else []
    return [f"- call {i + 1}: commit `{c['git_commit']}`, started {_or_na(c['started_at'])}: `{c['command']}`"
            for i, c in enumerate(calls)]


def _or_na(x) -> str:
    return "n/a" if x is None else str(x)


def _training_part(out: Path, stages: dict[str, StageRecord]) -> list[str]:
    """The training table, with the training (and, when the trainings had them, dev) curves plotted beside it."""
    train = {m: TrainRun.from_json(stages["train"].summary[m], f"stage train: summary.{m}") for m in METHODS}
    training_curves(train, out / "training_curves.png")
    if any(read_metrics(r.metrics).dev for r in train.values()):
        plot_runs({m: Path(r.metrics).parent for m, r in train.items()}, out / "dev_curves.png", "minutes",
                  "the six methods: training and held-out dev curves")
    return training_section(train)


def bank_section(banks: dict[str, BankSplit], groups: list[str]) -> list[str]:
    """Event rates per group of the dev and test banks (the banks stage's summary)."""
    L = ["## Bank event rates per group", "", "| split | " + " | ".join(groups) + " |",
         "|---|" + "---|" * len(groups)]
    for split, b in banks.items():
        rates = b.event_rate_per_group
        L.append(f"| {split} ({b.episodes} episodes) | " + " | ".join(
            f"{rates[g].events}/{rates[g].episodes} ({pct(rates[g].event_rate)}%)" if g in rates else "-"
            for g in groups) + " |")
    return L


def e1_section(e1: E1Results, status: dict[str, dict]) -> list[str]:
    """Table 1 of the six methods with their controls' verdict, then the readout ablation of ``cab``."""
    groups = e1.groups
    L = ["", "## E1 (Table 1): six methods, test bank, 95% hierarchical-bootstrap CIs (percent)", "",
         f"Always-fire F1 on this bank: {pct(e1.always_fire_f1)} (2E / (2E + N): the paper's F1 floor). "
         "One-shot F1 reads each episode's first trigger only (Premature: first trigger before t* - 20, of the "
         "events); step AUROC / AP rank the raw per-step score (AP of a constant = the in-window base rate). "
         "FC to beat always-fire: the False Completion below which the row's F1 would exceed always-fire's at the "
         "row's recall, (recall - p) / (1 - p) with p the bank's event rate (F1's own algebra; negative: its recall "
         "is below p, no False Completion would do).", "",
         "| method | F1 | False Completion | recall | FC to beat always-fire | group F1 (" + "/".join(groups)
         + ") | R_worst | one-shot F1 | Premature | step AUROC | step AP | vs controls |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in METHODS:
        k = method_key(e1, m)
        row = e1.row(k)
        test = row.test
        bound = None if test.recall is None else fc_to_beat_always_fire(test.recall, e1.n_events, e1.n_episodes)
        L.append(f"| {k} | {with_ci(*e1_cell(e1, k, 'f1'))} | {with_ci(*e1_cell(e1, k, 'false_completion'))} | "
                 f"{pct(test.recall)} | {pct(bound)} | "
                 + "/".join(pct(test.group_f1.get(g)) for g in groups)
                 + f" | {with_ci(*e1_cell(e1, k, 'r_worst'))} | {with_ci(test.oneshot.f1, row.ci_of('oneshot_f1'))}"
                 f" | {test.oneshot.premature}/{test.n_events} | {_num(test.step_auroc, 3)}"
                 f" | {_num(test.step_ap, 3)} | {status.get(str(k), {}).get('status', 'n/a')} |")
    L += ["", "## Readout ablation (the `cab` export)", "", "| readout | F1 | False Completion | R_worst |",
          "|---|---|---|---|"]
    for r in BPT_READOUTS:
        k = method_key(e1, "cab", r)
        L.append(f"| {k} | {with_ci(*e1_cell(e1, k, 'f1'))} | {with_ci(*e1_cell(e1, k, 'false_completion'))} | "
                 f"{with_ci(*e1_cell(e1, k, 'r_worst'))} |")
    return L


def position0_section(e1: E1Results, pos0: E1Results) -> list[str]:
    L = ["", "## Detection at chunk position 0 (BPT methods; the position-0 readout held over each stride-4 chunk)",
         "", "| method | F1, deployed stream | F1, position 0 | False Completion, deployed "
         "| False Completion, pos 0 |",
         "|---|---|---|---|---|"]
    for m in BPT_METHODS:
        k = method_key(e1, m)
        L.append(f"| {k} | {with_ci(*e1_cell(e1, k, 'f1'))} | {with_ci(*e1_cell(pos0, k, 'f1'))} | "
                 f"{with_ci(*e1_cell(e1, k, 'false_completion'))} | {with_ci(*e1_cell(pos0, k, 'false_completion'))} |")
    return L


def _diff(d: dict) -> str:
    return with_ci(d["diff"], d["ci"])


def controls_section(status: dict[str, dict]) -> list[str]:
    L = ["", "Full E1 table as written by evaluate.py: [e1/table.md](e1/table.md).", "",
         "## Controls (E1 from score files: constant score, each method's scores shuffled across episodes)", "",
         "Paired differences (the row minus the control, resampled episode by episode, frozen dev rules, percent "
         "points); \"learned\" = the paired F1 difference's CI above 0 against both controls.", "",
         "| method | F1 | constant F1 | shuffled F1 | F1 - constant | one-shot F1 - constant | step AP - constant "
         "| F1 - shuffled | status |", "|---|---|---|---|---|---|---|---|---|"]
    for k, row in status.items():
        c, sh = row["minus_constant"], row["minus_shuffled"]
        L.append(f"| {k} | {with_ci(*row['f1'])} | {with_ci(*row['constant'])} | {with_ci(*row['shuffled'])} | "
                 f"{_diff(c['f1'])} | {_diff(c['oneshot_f1'])} | {_diff(c['step_ap'])} | {_diff(sh['f1'])} | "
                 f"{row['status']} |")
    return L


def action_decoding(episodes: Path) -> str:
    """How the learned policies' actions were decoded, from the settings of the first record of ``episodes``."""
    with open(episodes) as f:
        first = f.readline()
    if not first.strip():
        raise ValueError(f"{episodes}: expected E2 episode records, the file is empty")
    held = json.loads(first)["settings"]
    if held["greedy"]:
        return "every token greedy (argmax)"
    return ("actions greedy (argmax), BPT tokens sampled" if held["greedy_actions"]
            else "actions and BPT tokens sampled (temperature 1)")


def e2_sections(e2: E2Results, e2_single: E2Results, scripted: E2Results, n_single: object,
                decoding: str) -> list[str]:
    """Table 2 (learned control), Single-SR and the scripted-control E2."""
    L = ["", "## E2 (Table 2): When x How on composites, learned control", "", f"Decoding: {decoding}.", "",
         "| export | How | switching | Composite-SR | SR_{2|1} | Premature | Overrun | episodes |",
         "|---|---|---|---|---|---|---|---|"]
    L += _e2_rows(e2, ("composite_sr", "sr2_given_1", "premature", "overrun"))
    L += ["", "E2 table as written by evaluate.py: [e2/table.md](e2/table.md).", "",
          f"## E2 Single-SR, learned control, {n_single} single tasks", "",
          "| export | How | switching | Single-SR | episodes |", "|---|---|---|---|---|"]
    L += _e2_rows(e2_single, ("single_sr",))
    L += ["", "Per-task episodes: [e2_single/episodes.jsonl](e2_single/episodes.jsonl).", "",
          "## E2 with scripted control (beyond the paper: the expert acts, each method's wrapper switches)", "",
          "Under FS nothing reads the scores: the FS rows are the same expert episodes for every method.", "",
          "| export | How | switching | Composite-SR | Premature | Overrun | Hit-in-window | episodes |",
          "|---|---|---|---|---|---|---|---|"]
    return L + _e2_rows(scripted, ("composite_sr", "premature", "overrun", "hit"))


def audit_section(out: Path, cases: dict) -> list[str]:
    L = ["", "## Audit (the `cab` export, `cab/full` rule on the test bank)", ""]
    for case, episode in cases.items():
        name = f"audit_{episode.replace('/', '_')}.png" if episode else None
        L.append(f"- {case.replace('_', ' ')}: " + (f"[{episode}](audit/{name})" if name else
                                                    "no such test episode under the frozen rule"))
    return L + ["- reliability: [audit/reliability.png](audit/reliability.png) ([json](audit/reliability.json))"]


def claim_differences(e1_dir: Path, e1: E1Results) -> dict[str, dict]:
    """The paired differences claims (a) and (b) are judged by (``claims.e1_comparisons``), on the e1 stage's own
    test scores under its frozen rules, with its bootstrap size: those of the stage's reference row as its results
    hold them, the others bootstrapped here against every row of the stage (R_worst's regret is taken over the
    methods evaluated together, so a subset of rows would give another R_worst than the table's)."""
    out, records = {}, None
    for row, others, _ in e1_comparisons(e1).values():
        keys = {k: f"{row} - {k}" for k in others}
        out.update({key: e1.paired[key] for key in keys.values() if key in e1.paired})
        if all(key in out for key in keys.values()):
            continue
        records = records if records is not None else read_scores(e1_dir / "scores_test.jsonl")
        everyone = tuple(m for m in e1.methods if m != str(row))
        found = paired_against(records, e1_dir / "calibration.json", str(row), everyone, e1.n_bootstrap)
        out.update({key: found[str(k)] for k, key in keys.items() if key not in out})
    return out


def claims_section(verdicts: list[dict], scripted: E2Results) -> list[str]:
    L = ["", "## Claims (judged from the CIs)", "",
         "(a) and (b) compare rows on the same test episodes: judged from their paired difference (resampled episode "
         "by episode, frozen dev rules), a CI containing 0 = inconclusive. (c) and (d) compare different rollouts: "
         "judged from the two runs' own CIs, overlap = inconclusive.", ""]
    L += [f"- {c['claim']}: **{c['verdict']}** ({c['numbers']})"
          + (f"; to decide it -- {c['lever']}" if c["lever"] else "") for c in verdicts]
    L += ["", "Claim (c) again under scripted control (the expert acts, so Overrun measures the switch alone; beyond "
          "the paper, same rule):", ""]
    L += [f"  - {m}: CD {with_ci(*row['cd'])} vs FS {with_ci(*row['fs'])}: **{row['verdict']}** (CD Premature "
          f"{with_ci(*row['cd_premature'])}; Composite-SR CD {with_ci(*row['cd_composite_sr'])} vs FS "
          f"{with_ci(*row['fs_composite_sr'])})" for m, row in scripted_overrun(scripted).items()]
    return L


def write_report(out: Path, command: str, commit: str, stages: dict[str, dict], preset=None,
                 levers: str = "") -> dict:
    """``out/report.md`` from the stages' results files and their markers (``stages``: ``run_stage``'s records);
    ``levers``: a lever ledger (``study.levers``) shown under the targets, "" for none."""
    records = {k: StageRecord.from_json(s, f"stage {k}") for k, s in stages.items()}
    e1, e2 = _load_e1(out / "e1" / "results.json"), _load_e2(out / "e2" / "results.json")
    status = versus_controls(out / "e1_controls")
    verdicts = claims(e1, e2, claim_differences(out / "e1", e1))
    scripted = _load_e2(out / "e2_scripted" / "results.json")
    L = _header(out, command, commit, records)
    L += ["", *selection_section(SelectionChoice.from_json(records["select"].summary, "stage select: summary"))]
    L += _training_part(out, records)
    L += bank_section(banks_from_json(records["banks"].summary, "stage banks: summary"), e1.groups)
    banks = {split: Bank.load(out / "banks" / split) for split in ("dev", "test")}
    L += mixture_section(banks, {split: behaviour_deal(b) for split, b in banks.items()})
    L += e1_section(e1, status)
    L += e1_by_kind_section(e1_by_kind(read_scores(out / "e1" / "scores_test.jsonl"),
                                       CalibrationFile.load(out / "e1" / "calibration.json"), banks["test"],
                                       [str(method_key(e1, m)) for m in METHODS]))
    L += position0_section(e1, _load_e1(out / "e1_position0" / "results.json"))
    L += controls_section(status)
    e2_single = _load_e2(out / "e2_single" / "results.json")
    L += e2_sections(e2, e2_single, scripted,
                     SingleSRSummary.from_json(records["e2_single"].summary, "stage e2_single: summary").tasks,
                     action_decoding(out / "e2_single" / "episodes.jsonl"))
    if preset is not None and preset.ablations:
        L += ["", *ablation_section(out, preset)]
    plots = sorted(p.name for p in (out / "audit").glob("audit_*.png"))
    L += audit_section(out, AuditSummary.from_json(records["audit"].summary, "stage audit: summary").cases)
    rows = target_rows(e1, status, e2, e2_single, event_share(banks["test"]))
    L += targets_section(rows)
    L += levers_section(None if not levers else load_levers(Path(levers), {t.key for t, _ in rows}), rows, levers)
    L += claims_section(verdicts, scripted)
    L += raw_files_section(out, e1)
    L.append("")
    atomic_write_text(out / "report.md", "\n".join(L))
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
