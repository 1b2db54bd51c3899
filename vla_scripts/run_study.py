"""The paper's study end to end on the embedded testbed (issue 11): one command, resumable, reported.

    python vla_scripts/run_study.py --preset smoke --out runs/study_smoke     # <= 3 minutes, CI
    python vla_scripts/run_study.py --preset full  --out runs/study           # <= 4 hours, resumable (make study)
    python vla_scripts/run_study.py --preset ablations --out runs/study      # full + the ablation rows
    python vla_scripts/run_study.py --preset learn --out runs/learn           # <= 30 min: does it still learn?
    python vla_scripts/run_study.py --preset full --out runs/study --levers docs/results/testbed_levers.jsonl
                                                # the report lists, per missed target, the levers tried on it

Stages (``prismatic_cab.study.pipeline``, a graph run on the box's 2 cores): data (noised-expert VPT
recordings -> shards), select (the preset's CaB-When sweep, by dev step AP), train (the six
``configs/testbed`` methods), exports, banks (dev/test), e1 (+ readout ablation), e1_controls, e2 (When x
How), e2_single (Single-SR, 32 tasks), e2_scripted (the expert acts, the wrappers switch), audit,
ablation_* (``ablations`` preset only), report. The ``ablations`` preset shares a folder with ``full``.
Each writes ``DIR/<stage>/.done`` and is skipped on rerun, so a stopped study
continues where it stopped. Sizes are the preset's (``prismatic_cab.study.presets``), written resolved to
``DIR/study_config.json``. Thin on purpose: the logic lives in ``prismatic_cab.study``. Last line: JSON.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import StudyCliConfig
from prismatic_cab.eval.core.switching import BPT_READOUTS
from prismatic_cab.study import learn, pipeline
from prismatic_cab.study import stages as study_stages
from prismatic_cab.study.levers import LedgerError, load_levers
from prismatic_cab.study.presets import METHODS, get_preset, same_study
from prismatic_cab.study.report import publish, write_report
from prismatic_cab.study.runner import utc_now
from prismatic_cab.util.cli import run_cli


def git_commit() -> str:
    proc = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pipeline.ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        return "unknown (not a git checkout)"
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=pipeline.ROOT,
                           capture_output=True, text=True).stdout.strip()
    return proc.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def earlier_invocations(old: dict, path: Path) -> list[dict]:
    """The calls that wrote ``path`` before this one, so a report written by a later checkout still names the
    commit each stage ran from (a file from before the list existed holds its one call's commit and command)."""
    if "invocations" in old:
        return old["invocations"]
    if "git_commit" not in old or "command" not in old:
        raise SystemExit(f"{path}: expected 'invocations' or 'git_commit' and 'command' (a study_config.json)")
    return [{"git_commit": old["git_commit"], "command": old["command"], "started_at": None}]


def main(argv: list[str]) -> dict:
    args = parse_cli(StudyCliConfig, argv)
    preset, out = get_preset(args.preset), Path(args.out).resolve()
    if args.levers:
        try:
            load_levers(Path(args.levers), None)   # a bad ledger stops the study now, not at its report
        except LedgerError as err:
            raise SystemExit(str(err)) from None
    out.mkdir(parents=True, exist_ok=True)
    command = " ".join([Path(sys.executable).name, "vla_scripts/run_study.py", *argv])
    commit = git_commit()
    config = {"preset": preset.to_json(), "out": str(out), "command": command, "git_commit": commit,
              "python": sys.executable, "methods": list(METHODS), "e1_readouts": list(BPT_READOUTS),
              "bank_behaviour": study_stages.behaviours(out, preset),
              "stages": [*(s.name for s in pipeline.stages_for(preset)), "report"]}
    config_path = out / "study_config.json"
    this_call = {"git_commit": commit, "command": command, "started_at": utc_now()}
    config["invocations"] = [this_call]
    if config_path.exists():
        old = json.loads(config_path.read_text())
        if not same_study(old["preset"], json.loads(json.dumps(config["preset"]))):   # tuples read back as lists
            raise SystemExit(f"out: {out} holds a study with other preset settings ({old['preset']['name']}); "
                             "use another --out")
        config["invocations"] = earlier_invocations(old, config_path) + [this_call]
    config_path.write_text(json.dumps(config, indent=1))
    start = time.perf_counter()
    if preset.pipeline == "learn":
        try:
            verdict = learn.run_learn(out, preset)
        except pipeline.StageError as err:
            raise SystemExit(str(err)) from None
        summary = {"out": str(out), "preset": preset.name, "seconds": round(time.perf_counter() - start, 2),
                   "learn": verdict, "report": str(out / "learn.json")}
        print(json.dumps(summary))
        return summary
    stages = {}
    try:
        stages.update(pipeline.run_all(out, preset))
        report_name = "report" if not preset.ablations else "report_ablations"
        report = pipeline.run_stage(out, report_name,
                                    lambda: ([], write_report(out, command, commit, stages, preset, args.levers)))
    except (pipeline.StageError, LedgerError) as err:
        raise SystemExit(str(err)) from None
    if args.publish:
        publish(out, Path(args.publish))
    summary = {"out": str(out), "preset": preset.name, "seconds": round(time.perf_counter() - start, 2),
               "stage_seconds": {k: s["seconds"] for k, s in stages.items()},
               "skipped": [k for k, s in {**stages, report_name: report}.items() if s["skipped"]],
               "report": str(out / "report.md"), "claims": report["summary"]["claims"]}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
