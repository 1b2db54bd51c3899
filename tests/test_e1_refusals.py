"""E1 refusals that write nothing (issue 20, cases 3 and 6), as a user meets them on ``evaluate.py --mode e1``.

Why: a refused E1 rerun from banks + exports rescored both banks and rewrote ``scores_*.jsonl`` and
``speed.json`` before refusing; a test-side error left a ``calibration.json`` that refused the corrected
rerun; an empty dev file wrote an empty ``calibration.json`` and then a ``KeyError``; a calibration or a
dev file without a method ended in a traceback. Each case runs ``evaluate.py``'s ``main`` in this process
(``run_cli``: exit code 2 and one ``error:`` line, as from the shell) and asserts the line and that the
results folder is byte-identical afterwards (but for the empty lock file ``util.folder_lock`` leaves).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny_config
from eval_fixtures import load_evaluate_script, make_export, run_evaluate

from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
from prismatic_cab.eval.detection import e1_exports
from prismatic_cab.eval.detection.bank_builder import build_bank

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def evaluate():
    return load_evaluate_script()


def cli(evaluate, capsys, *args) -> tuple[int, str]:
    """(exit code, stderr) of ``evaluate.py ARGS`` run as its ``__main__`` does."""
    code, _, err = run_evaluate(evaluate, capsys, *args)
    return code, err


def refused(evaluate, capsys, folder: Path, *args) -> str:
    """Run a command that must be refused: its one ``error:`` line; the folder is byte-identical afterwards."""
    before = snapshot(folder)
    code, err = cli(evaluate, capsys, *args)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert snapshot(folder) == before
    return err


def snapshot(folder: Path) -> dict:
    """Every file's bytes, except an empty ``.lock`` (``util.folder_lock`` creates it in a fresh folder; E1 writes
    nothing there)."""
    files = {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    if files.get(".lock") == b"":
        del files[".lock"]
    return files


def score_file(path: Path, split: str, methods=("cab/full", "binary"), seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    records = []
    for task in ("mine:dirt", "craft:oak_planks"):
        for i in range(4):
            t_star = int(rng.integers(10, 30)) if i % 2 else None
            bump = np.exp(-0.5 * ((np.arange(40) - t_star) / 3.0) ** 2) if t_star is not None else 0.0
            for method in methods:
                records.append(ScoreRecord(method, f"{split}/{task.replace(':', '-')}-{i}", task, t_star,
                                           np.clip(bump + 0.3 * rng.random(40), 0, 1)))
    return write_scores(path, records)


# ------------------------------------------------------------------------------------ case 3, exports
def test_case3_a_refused_rerun_from_banks_and_exports_scores_and_writes_nothing(evaluate, capsys, tmp_path,
                                                                                monkeypatch):
    export = make_export(tmp_path / "cab", tiny_config("how-on"), seed=0)
    banks = {}
    for split in ("dev", "test"):
        banks[split] = tmp_path / f"bank_{split}"
        build_bank(banks[split], split, ["mine:dirt"], 2, ["expert:0.3"], horizon=16, progress=False)
    out = tmp_path / "e1"
    run = ["--mode", "e1", "--exports", f"[{export}]", "--bootstrap", "10", "--num_threads", "1", "--out", out]
    code, err = cli(evaluate, capsys, *run, "--dev_bank", banks["dev"], "--test_bank", banks["test"])
    assert code == 0, err
    assert {"scores_dev.jsonl", "scores_test.jsonl", "speed.json", "calibration.json", "results.json",
            "evaluate_config_e1.json"} <= set(snapshot(out))
    calls = []
    monkeypatch.setattr(e1_exports, "score_bank", lambda *a, **k: calls.append(a) or pytest.fail("scored"))
    cal = out / "calibration.json"
    # the command: rerun into the finished folder without --recalibrate
    err = refused(evaluate, capsys, out, *run, "--dev_bank", banks["dev"], "--test_bank", banks["test"])
    assert f"{cal} already holds a frozen calibration" in err and "--recalibrate true" in err
    # the frozen file with another criterion, with the dev bank as test bank, or with a method it lacks
    err = refused(evaluate, capsys, out, *run, "--calibration", cal, "--test_bank", banks["test"],
                  "--calibrate_by", "oneshot_f1")
    assert "field 'criterion' is 'f1' but this run has --calibrate_by oneshot_f1" in err
    err = refused(evaluate, capsys, out, *run, "--calibration", cal, "--test_bank", banks["dev"])
    assert f"the test bank {banks['dev']} shares episode 'dev/mine-dirt-0000'" in err and str(cal) in err
    err = refused(evaluate, capsys, out, *run, "--calibration", cal, "--test_bank", banks["test"],
                  "--readouts", "[full, after]")
    assert f"{cal}: field 'methods' has no rule for method 'cab/after'" in err
    # --recalibrate true on a dev bank that shares its episodes with the test bank
    err = refused(evaluate, capsys, out, *run, "--dev_bank", banks["test"], "--test_bank", banks["test"],
                  "--recalibrate", "true")
    assert "share episode 'test/mine-dirt-0000' (2 in all)" in err
    assert calls == []   # every refusal came before the first policy call


# ----------------------------------------------------------------------------- case 3, score files
def test_case3_a_test_side_error_leaves_no_calibration_and_the_corrected_rerun_runs(evaluate, capsys, tmp_path):
    dev = score_file(tmp_path / "dev.jsonl", "dev")
    good = score_file(tmp_path / "test.jsonl", "test", seed=1)
    lines = good.read_text().splitlines(keepends=True)
    (tmp_path / "cut.jsonl").write_text("".join(lines[:-1]))   # binary lost its last test episode
    out = tmp_path / "e1"
    out.mkdir()
    run = ["--mode", "e1", "--dev_scores", dev, "--bootstrap", "10", "--out", out]
    err = refused(evaluate, capsys, out, *run, "--test_scores", tmp_path / "cut.jsonl")
    assert "method 'binary' is not scored on the same episodes as 'cab/full'" in err
    assert not (out / "calibration.json").exists()
    code, err = cli(evaluate, capsys, *run, "--test_scores", good)   # the corrected rerun: not refused
    assert code == 0, err
    assert json.loads((out / "calibration.json").read_text())["provenance"]["dev_source"] == str(dev)


def test_case3_an_empty_dev_score_file_is_one_line_and_writes_no_calibration(evaluate, capsys, tmp_path):
    (tmp_path / "empty.jsonl").write_text("")
    test = score_file(tmp_path / "test.jsonl", "test")
    out = tmp_path / "e1"
    out.mkdir()
    err = refused(evaluate, capsys, out, "--mode", "e1", "--dev_scores", tmp_path / "empty.jsonl", "--test_scores",
                  test, "--out", out)
    assert f"error: {tmp_path / 'empty.jsonl'}: no dev score records (an empty file)" in err
    assert snapshot(out) == {}


# ------------------------------------------------------------------------------------------ case 6
def test_case6_a_method_without_a_rule_or_without_dev_scores_is_one_line(evaluate, capsys, tmp_path):
    dev = score_file(tmp_path / "dev.jsonl", "dev")
    test = score_file(tmp_path / "test.jsonl", "test", seed=1)
    out = tmp_path / "e1"
    code, err = cli(evaluate, capsys, "--mode", "e1", "--dev_scores", dev, "--test_scores", test, "--out", out,
                    "--bootstrap", "10")
    assert code == 0, err
    # the user drops a method from the frozen file and evaluates the test scores with it
    cal = json.loads((out / "calibration.json").read_text())
    del cal["methods"]["binary"]
    (tmp_path / "cal.json").write_text(json.dumps(cal))
    frozen = tmp_path / "frozen"
    code, err = cli(evaluate, capsys, "--mode", "e1", "--calibration", out / "calibration.json", "--test_scores", test,
                    "--out", frozen, "--bootstrap", "10")
    assert code == 0, err
    err = refused(evaluate, capsys, frozen, "--mode", "e1", "--calibration", tmp_path / "cal.json", "--test_scores",
                  test, "--out", frozen, "--bootstrap", "10")
    assert f"{tmp_path / 'cal.json'}: field 'methods' has no rule for method 'binary', which {test} scores" in err
    # a test file with a method the dev file lacks
    extra = score_file(tmp_path / "extra.jsonl", "test", methods=("cab/full", "binary", "hazard"), seed=1)
    err = refused(evaluate, capsys, out, "--mode", "e1", "--dev_scores", dev, "--test_scores", extra, "--out", out,
                  "--recalibrate", "true", "--bootstrap", "10")
    assert f"{extra}: method 'hazard' has no dev scores in {dev}" in err
