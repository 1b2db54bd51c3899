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

from prismatic_cab.study.pipeline import STAGES
from prismatic_cab.study.presets import get_preset
from prismatic_cab.study.report import FAILS, HOLDS, OPEN, better

ROOT = Path(__file__).resolve().parents[1]
CLAIMS = ("(a) CaB-When has the lowest R_worst", "(b) the full kernel beats", "(c) CD cuts Overrun",
          "(d) How-ON >= How-OFF")


def _run(out: Path) -> tuple[dict, float]:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "run_study.py"), "--preset", "smoke",
                           "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), time.perf_counter() - start


def test_verdict_rule():
    assert better((0.2, [0.1, 0.3]), (0.6, [0.5, 0.7]), lower_is_better=True) == HOLDS
    assert better((0.6, [0.5, 0.7]), (0.2, [0.1, 0.3]), lower_is_better=True) == FAILS
    assert better((0.4, [0.2, 0.6]), (0.5, [0.3, 0.7]), lower_is_better=False) == OPEN
    assert better((None, [None, None]), (0.5, [0.3, 0.7]), lower_is_better=False) == OPEN


def test_presets_are_validated_and_name_the_field():
    from dataclasses import replace
    with pytest.raises(ValueError, match="e2_composites"):
        replace(get_preset("smoke"), e2_composites=("mine:stone+craft:furnace",))
    with pytest.raises(ValueError, match="preset"):
        get_preset("medium")


def test_smoke_study_end_to_end_and_resume(tmp_path):
    out = tmp_path / "study"
    first, seconds = _run(out)
    print(f"smoke study: {seconds:.1f}s, stages {first['stage_seconds']}")
    assert first["skipped"] == []
    for name, _ in STAGES:
        marker = json.loads((out / name / ".done").read_text())
        assert {"command", "seconds", "summary"} <= set(marker), name
    assert (out / "report" / ".done").exists()
    config = json.loads((out / "study_config.json").read_text())
    assert config["preset"]["name"] == "smoke" and config["preset"]["max_steps"] == get_preset("smoke").max_steps
    for rel in ("e1/results.json", "e1/table.md", "e1/calibration.json", "e1_controls/eval/results.json",
                "e1_controls/eval/table.md", "e2/results.json", "e2/table.md", "audit/reliability.png",
                "audit/reliability.json", "report.md"):
        assert (out / rel).is_file(), rel
    assert list((out / "audit").glob("audit_*.png")), "no audit plot"
    for m in ("binary", "hazard", "progress", "signed_distance", "cab_when", "cab"):
        assert (out / "exports" / m / "model.safetensors").is_file(), m
    report = (out / "report.md").read_text()
    for section in ("## E1 (Table 1)", "## Readout ablation", "## Controls", "## E2 (Table 2)",
                    "## Bank event rates", "## Wall time per stage", "reliability.png", "git commit"):
        assert section in report, section
    verdicts = [line for line in report.splitlines() if line.startswith("- (")]
    assert len(verdicts) == 4 and all(v.startswith(f"- {c}") for v, c in zip(verdicts, CLAIMS)), verdicts
    assert all(any(f"**{w}**" in v for w in (HOLDS, FAILS, OPEN)) for v in verdicts), verdicts

    second, seconds = _run(out)
    assert set(second["skipped"]) == {name for name, _ in STAGES} | {"report"}
    assert seconds < 15, f"a fully done study took {seconds:.1f}s to re-check"


def test_demo_recordings_noise_argument(tmp_path):
    from prismatic_cab.sim.demo_data import make_demo_recordings
    with pytest.raises(ValueError, match="noise"):
        make_demo_recordings(tmp_path, ["craft:crafting_table"], 1, seed=0, noise=1.5)
    truth = make_demo_recordings(tmp_path / "r", ["craft:crafting_table"], 1, seed=0, noise=0.3)
    assert truth["noise"] == 0.3 and len(truth["episodes"]) == 1
    assert (tmp_path / "r" / f"{truth['episodes'][0]['recording']}.mp4").is_file()
