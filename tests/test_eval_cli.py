"""``vla_scripts/evaluate.py`` end to end: E1 from score files and from banks + exports, E2, audit, refusals, layering.

One real subprocess runs the script as a user would (E1 from score files); the other modes run
the script's own ``main`` through ``run_cli`` in this process (the same code as ``__main__``,
exit code 2 and one ``error:`` line included) so the file stays within its time budget.
"""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny_config
from eval_fixtures import load_evaluate_script, make_export, run_evaluate

from prismatic_cab.conf import BPTCompletionConfig, ModelConfig
from prismatic_cab.eval.core.calibration_file import CalibrationEntry, CalibrationFile
from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.eval.detection.bank_builder import build_bank
from prismatic_cab.util.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "vla_scripts" / "evaluate.py"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
TEST_KEYS = {"tp", "fn", "fp", "tn", "precision", "recall", "f1", "false_completion", "group_f1", "r_worst"}
E2_KEYS = {"single_sr", "composite_sr", "sr2_given_1", "premature", "overrun", "hit", "n_episodes", "ci"}
EPISODE_KEYS = {"export", "switching", "tasks", "seed", "first_success", "switch_step", "success"}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def evaluate():
    return load_evaluate_script()


def _cli(evaluate, capsys, *args) -> tuple[int, dict | None, str]:
    """Run evaluate.py's main as its ``__main__`` does: (exit code, last-line JSON summary, stderr)."""
    code, out, err = run_evaluate(evaluate, capsys, *args)
    lines = out.strip().splitlines()
    return code, (json.loads(lines[-1]) if code == 0 and lines else None), err


def _ci_ok(ci: dict) -> None:
    for metric, pair in ci.items():
        if isinstance(pair, dict):  # group_f1: {group: [lo, hi]}
            _ci_ok(pair)
        elif pair is not None and pair[0] is not None:
            assert 0.0 <= pair[0] <= pair[1] <= 1.0, (metric, pair)


# -------------------------------------------------------------------------------- E1 from score files
def _score_file(path: Path, split: str, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    records = []
    for task in ("mine:dirt", "craft:oak_planks", "combat:cow"):
        for i in range(6):
            t_star = int(rng.integers(10, 40)) if i % 3 else None
            t = np.arange(50)
            bump = np.exp(-0.5 * ((t - t_star) / 3.0) ** 2) if t_star is not None else 0.0
            episode = f"{split}/{task.replace(':', '-')}-{i}"
            for method, noise in (("cab/full", 0.1), ("binary", 0.4)):
                scores = np.clip(bump + noise * rng.random(50), 0, 1)
                records.append(ScoreRecord(method, episode, task, t_star, scores))
    return write_scores(path, records)


def test_e1_from_score_files_calibrates_once_and_evaluates_a_frozen_calibration(evaluate, capsys, tmp_path):
    dev, test = _score_file(tmp_path / "dev.jsonl", "dev", 0), _score_file(tmp_path / "test.jsonl", "test", 1)
    out = tmp_path / "e1"
    args = ["--mode", "e1", "--dev_scores", dev, "--test_scores", test, "--out", out, "--bootstrap", "50"]
    proc = subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], env=ENV, capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["mode"] == "e1" and set(summary["methods"]) == {"cab/full", "binary"}
    results = json.loads((out / "results.json").read_text())
    assert (out / "table.md").is_file() and "cab/full" in (out / "table.md").read_text()
    calibration = json.loads((out / "calibration.json").read_text())
    assert set(calibration["methods"]) == {"cab/full", "binary"}
    for method, r in results["methods"].items():
        assert {"theta", "L"} <= set(r["calibration"])
        assert r["calibration"]["L"] == calibration["methods"][method]["rule"]["L"]
        assert TEST_KEYS <= set(r["test"]) and set(r["test"]["group_f1"]) == {"mine", "craft", "combat"}
        assert r["test"]["tp"] + r["test"]["fn"] + r["test"]["fp"] + r["test"]["tn"] == 18
        for key in ("precision", "recall", "f1", "false_completion", "r_worst"):
            assert r["test"][key] is None or 0.0 <= r["test"][key] <= 1.0, (key, r["test"][key])
        assert {"f1", "precision", "recall", "false_completion"} <= set(r["ci"])
        _ci_ok(r["ci"])
    # a second run into the same folder refuses to recalibrate (the frozen rule stays)
    frozen = (out / "calibration.json").read_bytes()
    code, _, err = _cli(evaluate, capsys, *args)
    assert code == 2 and err.count("\n") == 1 and "calibration.json already holds a frozen calibration" in err
    assert (out / "calibration.json").read_bytes() == frozen
    # --calibration: test only, with the frozen rules, and the same numbers
    out2 = tmp_path / "e1_frozen"
    code, summary, err = _cli(evaluate, capsys, "--mode", "e1", "--test_scores", test, "--calibration",
                              out / "calibration.json", "--out", out2, "--bootstrap", "50")
    assert code == 0, err
    assert not (out2 / "calibration.json").exists() and summary["calibration"] == str(out / "calibration.json")
    again = json.loads((out2 / "results.json").read_text())
    assert {m: r["test"] for m, r in again["methods"].items()} == {m: r["test"] for m, r in results["methods"].items()}
    code, _, err = _cli(evaluate, capsys, "--mode", "e1", "--dev_scores", dev, "--test_scores", test,
                        "--calibration", out / "calibration.json", "--out", out2)
    assert code == 2 and "dev_scores/calibration" in err


def test_e1_reads_gzip_score_files_as_published_with_the_same_results(evaluate, capsys, tmp_path):
    dev, test = _score_file(tmp_path / "dev.jsonl", "dev", 0), _score_file(tmp_path / "test.jsonl", "test", 1)
    packed = {}
    for name, path in (("dev", dev), ("test", test)):
        packed[name] = tmp_path / f"{name}.jsonl.gz"
        packed[name].write_bytes(gzip.compress(path.read_bytes(), mtime=0))
    runs = {}
    for kind, (d, t) in {"plain": (dev, test), "gzip": (packed["dev"], packed["test"])}.items():
        code, _, err = _cli(evaluate, capsys, "--mode", "e1", "--dev_scores", d, "--test_scores", t,
                            "--out", tmp_path / kind, "--bootstrap", "20")
        assert code == 0, err
        runs[kind] = json.loads((tmp_path / kind / "results.json").read_text())["methods"]
    assert {m: (r["test"], r["ci"]) for m, r in runs["gzip"].items()} == \
        {m: (r["test"], r["ci"]) for m, r in runs["plain"].items()}
    packed["test"].write_bytes(packed["test"].read_bytes()[:-9])            # a cut download
    code, _, err = _cli(evaluate, capsys, "--mode", "e1", "--dev_scores", packed["dev"], "--test_scores",
                        packed["test"], "--out", tmp_path / "cut", "--bootstrap", "20")
    assert code == 2 and "test.jsonl.gz: not a complete gzip file" in err


# ----------------------------------------------------------------- E1 from banks + exports, E2, audit
@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    exports = [make_export(root / "cab_on", tiny_config("how-on"), seed=0),
               make_export(root / "cab_off", tiny_config("how-off"), seed=1)]
    banks = {}
    for split in ("dev", "test"):
        banks[split] = root / f"bank_{split}"
        build_bank(banks[split], split, ["craft:oak_planks"], 2, ["expert:0.3"], horizon=40, progress=False)
    return root, exports, banks


@pytest.fixture(scope="module")
def e1_banks(setup, evaluate):
    root, exports, banks = setup
    out = root / "e1"
    capsys_free = _CapturedCli(evaluate)
    code, summary, err = capsys_free("--mode", "e1", "--dev_bank", banks["dev"], "--test_bank", banks["test"],
                                     "--exports", f"[{exports[0]}, {exports[1]}]", "--readouts", "[full, learnable]",
                                     "--out", out, "--bootstrap", "20", "--num_threads", "1")
    assert code == 0, err
    return out, summary


class _CapturedCli:
    """``_cli`` for module-scoped fixtures (no capsys there): stdout/stderr captured by redirection."""

    def __init__(self, evaluate):
        self.evaluate = evaluate

    def __call__(self, *args):
        import contextlib
        import io

        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                run_cli(self.evaluate.main, [str(a) for a in args])
                code = 0
            except SystemExit as e:
                code = e.code
        lines = out.getvalue().strip().splitlines()
        return code, (json.loads(lines[-1]) if code == 0 and lines else None), err.getvalue()


def test_e1_from_banks_and_exports_with_the_learnable_readout(e1_banks):
    out, summary = e1_banks
    methods = {"cab_on/full", "cab_on/learnable", "cab_off/full", "cab_off/learnable"}
    assert set(summary["methods"]) == methods
    for name in ("scores_dev.jsonl", "scores_test.jsonl", "results.json", "table.md", "calibration.json"):
        assert (out / name).is_file(), name
    results = json.loads((out / "results.json").read_text())
    assert set(results["methods"]) == methods
    for r in results["methods"].values():
        assert TEST_KEYS <= set(r["test"]) and {"theta", "L"} <= set(r["calibration"])
    cal = json.loads((out / "calibration.json").read_text())["methods"]
    for m in methods:
        assert (cal[m]["head"], cal[m]["K"], cal[m]["readout"]) == ("bpt", 20, m.split("/")[1])
        assert (cal[m]["learnable"] is not None) == m.endswith("/learnable")  # frozen dev-fit weights travel
    lines = (out / "scores_test.jsonl").read_text().splitlines()
    assert len(lines) == 4 * 2 and {json.loads(line)["method"] for line in lines} == methods


def test_e2_fs_and_cd_on_a_composite(setup, e1_banks, evaluate, capsys):
    root, exports, _ = setup
    out = root / "e2"
    code, summary, err = _cli(evaluate, capsys, "--mode", "e2", "--exports", f"[{exports[0]}, {exports[1]}]",
                              "--calibration", e1_banks[0] / "calibration.json", "--switching", "[fs, cd]",
                              "--tasks", "[mine:oak_log+craft:crafting_table]", "--episodes_per_task", "1",
                              "--horizon", "32", "--videos_per_task", "1", "--bootstrap", "20", "--num_threads", "1",
                              "--out", out)
    assert code == 0, err
    entries = json.loads((out / "results.json").read_text())["entries"]
    assert {(e["export"], e["switching"]) for e in entries} == {(n, s) for n in ("cab_on", "cab_off")
                                                                  for s in ("fs", "cd")}
    for e in entries:
        assert E2_KEYS <= set(e) and e["n_episodes"] == 1 and e["single_sr"] is None
        for m in ("composite_sr", "sr2_given_1", "premature", "overrun", "hit"):
            assert e[m] is None or 0.0 <= e[m] <= 1.0, (m, e[m])
        _ci_ok(e["ci"])
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 4
    for r in records:
        assert EPISODE_KEYS <= set(r) and r["tasks"] == ["mine:oak_log", "craft:crafting_table"]
        assert len(r["first_success"]) == 2 and r["success"] == all(t is not None for t in r["first_success"])
        if r["switching"] == "fs":
            assert r["switch_step"] == 16  # the horizon split uniformly
    assert len(list((out / "videos").rglob("*.mp4"))) == 4  # the first episode of each (export, mode)
    assert (out / "table.md").is_file() and summary["episodes"] == 4


def test_audit_writes_plots_scores_and_reliability(setup, e1_banks, evaluate, capsys):
    root, exports, banks = setup
    out = root / "audit"
    code, summary, err = _cli(evaluate, capsys, "--mode", "audit", "--export", exports[0], "--bank", banks["test"],
                              "--calibration", e1_banks[0] / "calibration.json", "--out", out, "--num_threads", "1")
    assert code == 0, err
    pngs = sorted(out.glob("audit_*.png"))
    assert len(pngs) == 2 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    rows = [json.loads(line) for line in (out / "audit.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(len(r["scores"]) == len(r["S"]) == 40 for r in rows)
    table = json.loads((out / "reliability.json").read_text())
    assert table["steps"] == 2 * 40 and sum(b["n"] for b in table["bins"]) == 80
    assert (out / "reliability.png").read_bytes()[:4] == b"\x89PNG" and summary["ece"] == table["ece"]
    other = CalibrationFile()
    other.add(CalibrationEntry(method="other/full", rule=SwitchRule("full", 1.0, 4), head="bpt", K=20, readout="full"))
    code, _, err = _cli(evaluate, capsys, "--mode", "audit", "--export", exports[0], "--bank", banks["test"],
                        "--calibration", other.save(root / "other.json"), "--out", root / "audit2")
    assert code == 2 and err.count("\n") == 1 and "has no rule for method 'cab_on/full'" in err, err


# ------------------------------------------------------------------------------- refusal at E2 time
def test_e2_cli_refuses_a_calibration_of_another_k_or_method(evaluate, capsys, tmp_path):
    export = make_export(tmp_path / "k40", ModelConfig(completion=BPTCompletionConfig(how_on=True, K=40)), seed=2)
    for method, message in (("k40/full", "field 'methods.k40/full.K' is 20 but this run has K = 40"),
                            ("cab/full", "has no rule for method 'k40/full'")):
        cal = CalibrationFile()
        cal.add(CalibrationEntry(method=method, rule=SwitchRule("full", 1.0, 4), head="bpt", K=20, readout="full"))
        path = cal.save(tmp_path / f"{method.split('/')[0]}.json")
        code, _, err = _cli(evaluate, capsys, "--mode", "e2", "--exports", f"[{export}]", "--calibration", path,
                            "--switching", "[cd]", "--tasks", "[mine:dirt]", "--episodes_per_task", "1",
                            "--horizon", "8", "--out", tmp_path / "out")
        assert code == 2, err
        assert err.count("\n") == 1 and err.startswith(f"error: {path}: ") and message in err, err


# ------------------------------------------------------------------------------------------ layering
def test_evaluation_never_imports_training_code(tmp_path):
    export = make_export(tmp_path / "cab", tiny_config("how-on"), seed=0)
    code = f"""
import importlib, importlib.util, pkgutil, sys
import numpy as np
import prismatic_cab.eval as pkg
for m in pkgutil.walk_packages(pkg.__path__, "prismatic_cab.eval."):
    importlib.import_module(m.name)
for script in ("evaluate", "build_bank"):
    spec = importlib.util.spec_from_file_location(script, "{ROOT}/vla_scripts/" + script + ".py")
    sys.modules[script] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sys.modules[script])
# and what a run does at load and inference time (lazy imports included)
from prismatic_cab.eval.detection.bank import BankEpisode, EpisodeData
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.eval.detection.scoring import score_episodes
p = EvalPolicy.load("{export}")
T = 5
d = EpisodeData(BankEpisode("e", "mine:dirt", "Dig.", None, "x", None, T), np.zeros((T, 224, 224, 3), np.uint8),
                np.zeros(T, np.int64), np.zeros(T, np.int64))
score_episodes(p, [d])
bad = sorted(m for m in sys.modules if m.startswith("prismatic_cab.training"))
assert not bad, bad
print(len([m for m in sys.modules if m.startswith("prismatic_cab.eval.")]))
"""
    proc = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert int(proc.stdout.strip()) >= 19  # every evaluation module was imported
