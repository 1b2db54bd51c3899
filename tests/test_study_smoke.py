"""The testbed study's smoke preset end to end (issue 11), as CI runs it: every stage's real entrypoint.

Why a subprocess: this is exactly ``vla_scripts/run_study.py --preset smoke``, the command a user runs.
It checks that every table, plot and the report with its four verdict lines exist (not the numbers: the
smoke models are 20 steps old), and that a rerun skips every stage through the done markers in seconds.
Also unit-checks the verdict rule (CIs separate -> holds / does not hold, overlap -> inconclusive) and the
noise argument of the training-data generator (no subprocess).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from prismatic_cab.eval.closed_loop.e2_types import E2Results
from prismatic_cab.eval.core.results import E1Results
from prismatic_cab.study import pipeline
from prismatic_cab.study.claims import FAILS, HOLDS, OPEN
from prismatic_cab.study.learn import LEARN_ROWS, learn_verdict
from prismatic_cab.study.pipeline import Stage, stages_for
from prismatic_cab.study.presets import get_preset
from prismatic_cab.study.raw_files import RAW_FILES
from prismatic_cab.study.report import publish
from prismatic_cab.study.versus_controls import paired_against_constant
from prismatic_cab.training.curves import read_metrics

ROOT = Path(__file__).resolve().parents[1]
CLAIMS = ("(a) CaB-When has the lowest R_worst", "(b) the full kernel beats", "(c) CD cuts Overrun",
          "(d) How-ON >= How-OFF")


def _run(out: Path) -> tuple[dict, float]:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "run_study.py"), "--preset", "smoke",
                           "--out", str(out), "--levers", str(ROOT / "docs" / "results" / "testbed_levers.jsonl")],
                          capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), time.perf_counter() - start


def test_presets_are_validated_and_name_the_field():
    from dataclasses import replace
    with pytest.raises(ValueError, match="e2_composites"):
        replace(get_preset("smoke"), e2_composites=("mine:stone+craft:furnace",))
    with pytest.raises(ValueError, match="preset"):
        get_preset("medium")
    bank_like = get_preset("learn_bank_like")   # no-event segments only of the preset's own tasks
    with pytest.raises(ValueError, match="shards_extra.*the preset's tasks"):
        replace(bank_like, tasks=bank_like.tasks[:2], e2_composites=("combat:cow+craft:crafting_table",),
                e2_single_tasks=())
    assert replace(bank_like, shards_extra=bank_like.shards_extra[:6] + ("--tasks", "[craft:stick]"),
                   tasks=("craft:stick",), e2_composites=("craft:stick+craft:stick",), e2_single_tasks=()).tasks


def test_scheduler_respects_needs_and_fills_both_cores(tmp_path, monkeypatch):
    """Stages start once their needs are done, 1-core stages run side by side, a 2-core one runs alone."""
    events, lock = [], __import__("threading").Lock()

    def body(name, hold):
        def run(out, p):
            with lock:
                events.append(("start", name))
            time.sleep(hold)
            with lock:
                events.append(("end", name))
            return [], {"name": name}
        return run
    table = (Stage("a", body("a", 0.05), (), 2), Stage("b", body("b", 0.3), ("a",), 1),
             Stage("c", body("c", 0.3), ("a",), 1), Stage("d", body("d", 0.05), ("b", "c"), 2),
             Stage("x", body("x", 0.01), ("d",), 1, ablation=True))
    monkeypatch.setattr(pipeline, "STAGES", table)
    records = pipeline.run_all(tmp_path, get_preset("full"), cores=2)
    assert list(records) == ["a", "b", "c", "d"]   # the full preset has no ablation rows: "x" is not run
    at = {e: i for i, e in enumerate(events)}
    assert at[("end", "a")] < min(at[("start", "b")], at[("start", "c")])
    assert max(at[("start", "b")], at[("start", "c")]) < min(at[("end", "b")], at[("end", "c")])  # side by side
    assert at[("start", "d")] > max(at[("end", "b")], at[("end", "c")])
    assert all((tmp_path / n / ".done").exists() for n in "abcd")
    events.clear()
    assert list(pipeline.run_all(tmp_path, get_preset("full"))) == ["a", "b", "c", "d"] and events == []  # markers

    # a stage waits for its needs even when a core is free
    events.clear()
    monkeypatch.setattr(pipeline, "STAGES", (Stage("slow", body("slow", 0.3), (), 1),
                                             Stage("late", body("late", 0.01), ("slow",), 1)))
    pipeline.run_all(tmp_path / "needs", get_preset("full"))
    assert events.index(("start", "late")) > events.index(("end", "slow")), events
    # two 2-core stages never overlap on a 2-core budget, though neither needs the other
    events.clear()
    monkeypatch.setattr(pipeline, "STAGES", (Stage("t1", body("t1", 0.2), (), 2), Stage("t2", body("t2", 0.01), (), 2)))
    pipeline.run_all(tmp_path / "cores", get_preset("full"), cores=2)
    assert events.index(("start", "t2")) > events.index(("end", "t1")), events

    def boom(out, p):
        raise RuntimeError("stage b broke")
    monkeypatch.setattr(pipeline, "STAGES", (Stage("a2", body("a2", 0.01), (), 1), Stage("b2", boom, ("a2",), 1),
                                             Stage("c2", body("c2", 0.01), ("b2",), 1)))
    with pytest.raises(RuntimeError, match="stage b broke"):
        pipeline.run_all(tmp_path, get_preset("full"))
    assert not (tmp_path / "c2" / ".done").exists()


def test_smoke_study_end_to_end_and_resume(tmp_path):
    out = tmp_path / "study"
    first, seconds = _run(out)
    print(f"smoke study: {seconds:.1f}s, stages {first['stage_seconds']}")
    assert first["skipped"] == []
    names = [s.name for s in stages_for(get_preset("smoke"))]
    assert "ablation_e2" in names and "select" in names
    for name in names:
        marker = json.loads((out / name / ".done").read_text())
        assert {"command", "seconds", "summary"} <= set(marker), name
    assert (out / "report_ablations" / ".done").exists()   # the smoke preset has one ablation row
    config = json.loads((out / "study_config.json").read_text())
    assert config["preset"]["name"] == "smoke" and config["preset"]["max_steps"] == get_preset("smoke").max_steps
    for rel in ("e1/results.json", "e1/table.md", "e1/calibration.json", "e1_controls/eval/results.json",
                "e1_controls/eval/table.md", "e2/results.json", "e2/table.md", "audit/reliability.png",
                "audit/reliability.json", "report.md", "select/choice.json", "e2_single/results.json",
                "e2_scripted/results.json", "ablations/e1/eval/results.json", "ablations/e2/K40/results.json",
                "training_curves.png", "e1_position0/results.json"):
        assert (out / rel).is_file(), rel
    assert list((out / "audit").glob("audit_*.png")), "no audit plot"
    for m in ("binary", "hazard", "progress", "signed_distance", "cab_when", "cab"):
        assert (out / "exports" / m / "model.safetensors").is_file(), m
    report = (out / "report.md").read_text()
    for section in ("## E1 (Table 1)", "## Readout ablation", "## Controls", "## E2 (Table 2)",
                    "## Bank event rates", "## Wall time per stage", "reliability.png", "git commit",
                    "## Setting selection", "## Training", "## E2 Single-SR", "## E2 with scripted control",
                    "## Ablations", "| K40 |", "## Detection at chunk position 0", "- success:", "- false trigger:",
                    "- late trigger:", "### Levers tried on the missed targets", "Sources: S1: ",
                    "| recall | FC to beat always-fire |", "## Bank behaviour mixture", "| noised experts |",
                    "| test bank episodes with an event (", "## E1 by behaviour", "| recall, noised experts |"):
        assert section in report, section
    assert "Decoding: actions greedy (argmax), BPT tokens sampled." in report   # the smoke preset's e2_greedy_actions
    verdicts = [line for line in report.splitlines() if line.startswith("- (")]
    assert len(verdicts) == 4 and all(v.startswith(f"- {c}") for v, c in zip(verdicts, CLAIMS)), verdicts
    assert all(any(f"**{w}**" in v for w in (HOLDS, FAILS, OPEN)) for v in verdicts), verdicts

    # issue 17/18: held-out dev curves in every training, selection by dev step AP, one-shot E1 beside the paper's
    for m in ("binary", "cab"):
        dev = read_metrics(out / "train" / m).dev
        assert [r["step"] for r in dev] == [5, 10] and dev[-1]["dev_window_auroc"] is not None, m
    choice = json.loads((out / "select" / "choice.json").read_text())
    assert choice["by"].startswith("step AP") and all("step_ap" in row for row in choice["f1"].values())
    first, second = (choice["f1"][name] for name, _ in get_preset("smoke").sweep)
    assert first["step_ap_minus_first"] is None and set(second["step_ap_minus_first"]) == {"diff", "ci"}
    assert "Decided" in report or "Not decided" in report
    e1 = json.loads((out / "e1" / "results.json").read_text())
    assert "always_fire_f1" in e1 and all("oneshot" in r["test"] for r in e1["methods"].values())
    assert "Always-fire F1 on this bank" in (out / "e1" / "table.md").read_text()
    assert (out / "dev_curves.png").is_file() and "dev window AUROC" in report
    assert "| one-shot F1 | Premature |" in report and "Always-fire F1 on this bank" in report
    # the learn preset's verdict on the smoke study's control scores (its stages are these same commands)
    controls = E1Results.load(out / "e1_controls" / "eval" / "results.json")
    paired = {m: paired_against_constant(out / "e1_controls", row, 50) for m, row in LEARN_ROWS.items()}
    single = E2Results.load(out / "e2_single" / "results.json")
    verdict = learn_verdict(controls, {m: read_metrics(out / "train" / m).dev[-1] for m in LEARN_ROWS}, paired, single)
    assert set(verdict["methods"]) == {"binary", "cab"} and verdict["constant"]["step_auroc"] in (0.5, None)
    for m, row in verdict["methods"].items():
        assert isinstance(row["learns"], bool) and set(row["minus_constant"]) == {"f1", "oneshot_f1", "step_ap"}
        dev = read_metrics(out / "train" / m).dev[-1]
        head = row["action_head"]
        assert head["beats_lookup"] == (dev["dev_loss_button"] < dev["dev_control_button_task"]) and \
            head["dev_control_button_task"] == dev["dev_control_button_task"] > 0
        assert row["single_sr"] == {"rate": single.entry(m, "fs").rates["single_sr"],
                                    "ci": single.entry(m, "fs").ci["single_sr"], "episodes": 1}, m

    published = publish(out, tmp_path / "docs" / "testbed.md")   # what docs/results/testbed.md is made with
    text = (tmp_path / "docs" / "testbed.md").read_text()
    assert "](testbed/training_curves.png)" in text and all(p.is_file() for p in published)
    assert {p.name for p in published} >= {"training_curves.png", "reliability.png", "study_config.json"}
    # issue 18 section 6: the raw files are published, and Table 1 comes back from them alone
    raw = tmp_path / "docs" / "testbed"
    assert all((raw / name).is_file() for name in RAW_FILES) and "## Raw files" in text
    command = next(line for line in text.splitlines() if line.startswith("python vla_scripts/evaluate.py"))
    again = subprocess.run([sys.executable, *command.replace("<folder>", str(raw)).replace(
        "/tmp/e1_again", str(tmp_path / "e1_again")).split()[1:]], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    table = json.loads((raw / "e1" / "results.json").read_text())["methods"]
    recomputed = json.loads((tmp_path / "e1_again" / "results.json").read_text())["methods"]
    assert {m: (r["test"], r["ci"]) for m, r in recomputed.items()} == \
        {m: (r["test"], r["ci"]) for m, r in table.items()}

    second, seconds = _run(out)
    assert set(second["skipped"]) == set(names) | {"report_ablations"}
    calls = json.loads((out / "study_config.json").read_text())["invocations"]   # both calls kept, in order
    assert len(calls) == 2 and calls[0]["started_at"] <= calls[1]["started_at"]
    assert "- call 1: commit" in report and "- call 2:" not in report   # the report was written by the first call
    assert seconds < 15, f"a fully done study took {seconds:.1f}s to re-check"


def test_demo_recordings_noise_argument(tmp_path):
    from prismatic_cab.sim.demo_data import make_demo_recordings
    with pytest.raises(ValueError, match="noise"):
        make_demo_recordings(tmp_path, ["craft:crafting_table"], 1, seed=0, noise=1.5)
    truth = make_demo_recordings(tmp_path / "r", ["craft:crafting_table"], 1, seed=0, noise=0.3)
    assert truth["noise"] == 0.3 and len(truth["episodes"]) == 1
    assert (tmp_path / "r" / f"{truth['episodes'][0]['recording']}.mp4").is_file()
