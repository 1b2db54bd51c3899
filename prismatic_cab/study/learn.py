"""``run_study.py --preset learn``: the quick answer to "does this stack still learn?" (issue 18), <= 30 minutes.

Why a preset of its own: the full study takes hours; a change to labels, crops, the model or the trainer
must be checkable in one sitting. It trains CaB and the binary baseline on the study's data and backbone
(with held-out dev curves), builds a dev and a test bank from the same kind of behaviour mixture as the
study (noised experts and the two trained policies), and evaluates E1 of both and of the constant-score
control (fire at every step). The last line says, per method, the dev window AUROC of its last dev pass,
the test step AUROC / AP, F1 and one-shot F1, each beside the constant control's and the bank's
always-fire F1, and whether the paired F1 / one-shot F1 differences against the constant control have CIs
above 0 ("learns") or not; and for the action head its last dev button loss beside the dev examples' task-lookup
control (``dev_pass.action_controls``) -- an action head that does not beat a lookup on the instruction has not
learned to act from the frames (the published trainings' case, issue 18's notes) -- and the learned-control
Single-SR of both policies over the preset's tasks (``e2_single``), the closed-loop answer to the same question.

The stages are the study's own bodies where they fit (data, training commands, bank and E1 commands),
over the two methods only; the folder layout is the study's, so its report tools read it.
"""

from __future__ import annotations

import json
from pathlib import Path

from prismatic_cab.eval.closed_loop.e2_types import E2Results
from prismatic_cab.eval.core.results import CONSTANT_CONTROL, E1Results, MethodId
from prismatic_cab.study.presets import StudyPreset
from prismatic_cab.study.runner import PY, SCRIPTS, THREADS, listing, run_commands, run_stage
from prismatic_cab.study.stages import (
    run_e1_controls,
    stage_banks,
    stage_data,
    stage_e2_single,
    stage_exports,
    train_all,
)
from prismatic_cab.study.versus_controls import paired_against_constant
from prismatic_cab.training.curves import read_metrics

LEARN_METHODS = ("binary", "cab")
LEARN_ROWS = {"binary": "binary", "cab": str(MethodId("cab", "full"))}   # method -> its E1 row


def stage_learn_train(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    trained = train_all("train", out, p, [(m, m, out / "train" / m, ()) for m in LEARN_METHODS])
    return trained["commands"], trained["runs"]


def stage_learn_e1(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """E1 of both methods (full readout), then the same score files with the constant control beside them."""
    e1 = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "banks" / "dev"),
          "--test_bank", str(out / "banks" / "test"), "--exports", listing(str(out / "exports" / m) for m in
                                                                            LEARN_METHODS),
          "--names", listing(LEARN_METHODS), "--readouts", "[full]", "--bootstrap", str(p.bootstrap),
          "--out", str(out / "e1"), "--recalibrate", "true", *THREADS]
    run_commands("e1", out, [("e1", e1)], 1)
    controls, summary = run_e1_controls("e1", out, p)
    return [e1, controls], summary


def learn_verdict(results: E1Results, last_dev: dict[str, dict], paired: dict[str, dict],
                  single_sr: E2Results) -> dict:
    """Per method: dev window AUROC, test metrics beside the constant control's, whether it beats the control
    (a paired F1 or one-shot F1 difference whose 95% CI lies above 0, and a step AUROC above 0.5), and its
    learned-control Single-SR with its 95% CI (``single_sr``: the e2_single results)."""
    const = results.row(CONSTANT_CONTROL).test
    out = {"always_fire_f1": results.always_fire_f1, "n_episodes": results.n_episodes,
           "n_events": results.n_events,
           "constant": {"f1": const.f1, "oneshot_f1": const.oneshot.f1, "step_auroc": const.step_auroc,
                        "step_ap": const.step_ap}, "methods": {}}
    for method, row_name in LEARN_ROWS.items():
        test = results.row(row_name).test
        above = {k: paired[method][k]["ci"][0] is not None and paired[method][k]["ci"][0] > 0
                 for k in ("f1", "oneshot_f1")}
        out["methods"][method] = {
            "dev_window_auroc": last_dev[method].get("dev_window_auroc"), "dev_loss": last_dev[method].get("dev_loss"),
            "step_auroc": test.step_auroc, "step_ap": test.step_ap, "f1": test.f1,
            "oneshot_f1": test.oneshot.f1, "premature": test.oneshot.premature,
            "minus_constant": {k: paired[method][k] for k in ("f1", "oneshot_f1", "step_ap")},
            "learns": (above["f1"] or above["oneshot_f1"]) and (test.step_auroc or 0.0) > 0.5,
            "action_head": action_head(last_dev[method])}
        entry = single_sr.entry(method, "fs")
        if entry is None:
            raise ValueError(f"e2_single/results.json: expected a Single-SR entry of {method!r} (fs)")
        rate, ci = entry.cell("single_sr")
        out["methods"][method]["single_sr"] = {"rate": rate, "ci": ci, "episodes": entry.n_single}
    return out


def action_head(dev: dict) -> dict:
    """The last dev pass's button loss against its task-lookup control; ``beats_lookup`` None without a control."""
    loss, lookup = dev.get("dev_loss_button"), dev.get("dev_control_button_task")
    return {"dev_loss_button": loss, "dev_control_button_task": lookup,
            "dev_button_acc_pos0": dev.get("dev_button_acc_pos0"),
            "beats_lookup": None if loss is None or lookup is None else loss < lookup}


def run_learn(out: Path, p: StudyPreset) -> dict:
    """Every stage in order (each resumable by its marker), then the verdict (also ``out/learn.json``)."""
    records = {}
    for name, body in (("data", stage_data), ("train", stage_learn_train),
                       ("exports", lambda out, p: stage_exports(out, p, LEARN_METHODS)),
                       ("banks", lambda out, p: stage_banks(out, p, LEARN_METHODS)), ("e1", stage_learn_e1),
                       ("e2_single", lambda out, p: stage_e2_single(out, p, LEARN_METHODS))):
        records[name] = run_stage(out, name, lambda body=body: body(out, p))
    results = E1Results.load(out / "e1_controls" / "eval" / "results.json")
    last_dev = {}
    for m in LEARN_METHODS:
        dev = read_metrics(out / "train" / m).dev
        last_dev[m] = dev[-1] if dev else {}
    paired = {m: paired_against_constant(out / "e1_controls", row, p.bootstrap) for m, row in LEARN_ROWS.items()}
    verdict = learn_verdict(results, last_dev, paired, E2Results.load(out / "e2_single" / "results.json"))
    verdict["stage_seconds"] = {k: r["seconds"] for k, r in records.items()}
    (out / "learn.json").write_text(json.dumps(verdict, indent=1))
    return verdict
