"""``calibration.json`` says where it came from, and every reader checks it (issue 20, case 2).

Why: a rule fitted on the *test* scores was accepted for test (F1 0.667 -> 0.933 on the demo); a
calibration from another export with the same name and K was accepted by E1, E2 and audit; an edited
``rule.kernel`` (full -> after) made E2 switch on the wrong readout with full's theta; L = 10000 loaded.
The module fixture calibrates export ``a/cab`` on a tiny dev bank; ``b/cab`` has the same name and K and
other weights. Each refusal is reproduced as a user would (edit a file, rerun ``evaluate.py`` in this
process via ``run_cli``) and must be one ``error:`` line that leaves the results folder byte-identical.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from conftest import tiny_config
from eval_fixtures import load_evaluate_script, make_export, run_evaluate

from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.scores_io import group_by_method, read_scores, stream_sha256
from prismatic_cab.eval.detection import e1_exports, scoring
from prismatic_cab.eval.detection.bank import Bank
from prismatic_cab.eval.detection.bank_builder import build_bank
from prismatic_cab.util.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def evaluate():
    return load_evaluate_script()


def cli(evaluate, capsys, *args) -> tuple[int, str]:
    code, _, err = run_evaluate(evaluate, capsys, *args)
    return code, err


def snapshot(folder: Path) -> dict:
    """Every file's bytes, except an empty ``.lock`` (``util.folder_lock`` creates it in a fresh folder)."""
    files = {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
    if files.get(".lock") == b"":
        del files[".lock"]
    return files


def refused(evaluate, capsys, folder: Path, *args) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    before = snapshot(folder)
    code, err = cli(evaluate, capsys, *args)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert snapshot(folder) == before
    return err


@pytest.fixture(scope="module")
def setup(tmp_path_factory, evaluate):
    """Exports a/cab and b/cab (same name and K, other weights), dev/test banks, and E1 of a/cab."""
    root = tmp_path_factory.mktemp("provenance")
    a = make_export(root / "a" / "cab", tiny_config("how-on"), seed=0)
    b = make_export(root / "b" / "cab", tiny_config("how-on"), seed=1)
    banks = {}
    for split in ("dev", "test"):
        banks[split] = root / f"bank_{split}"
        build_bank(banks[split], split, ["mine:dirt"], 2, ["expert:0.3"], horizon=16, progress=False)
    out = root / "e1"
    with contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            run_cli(evaluate.main, ["--mode", "e1", "--dev_bank", str(banks["dev"]), "--test_bank",
                                    str(banks["test"]), "--exports", f"[{a}]", "--bootstrap", "10",
                                    "--num_threads", "1", "--out", str(out)])
        except SystemExit:
            pytest.fail(err.getvalue())
    return {"root": root, "a": a, "b": b, "banks": banks, "e1": out, "cal": out / "calibration.json"}


def test_the_calibration_records_its_provenance(setup):
    d = json.loads(setup["cal"].read_text())
    assert d["version"] == 3 and d["L_grid"] == [1, 2, 4, 8, 12, 16, 24, 32, 40]
    dev = Bank.load(setup["banks"]["dev"])
    assert d["provenance"] == {"dev_source": str(setup["banks"]["dev"]),
                               "dev_episodes": sorted(e.recording for e in dev.episodes)}
    weights = json.loads((setup["a"] / "manifest.json").read_text())["sha256"]
    streams = group_by_method(read_scores(setup["e1"] / "scores_dev.jsonl"))
    assert d["methods"]["cab/full"]["provenance"] == {"scores_sha256": stream_sha256(streams["cab/full"]),
                                                      "export": str(setup["a"]), "weights_sha256": weights}


def test_a_rule_fitted_on_the_test_scores_is_refused_for_test(setup, evaluate, capsys):
    root, e1 = setup["root"], setup["e1"]
    dev, test = e1 / "scores_dev.jsonl", e1 / "scores_test.jsonl"
    wrong = root / "fitted_on_test"   # the user swapped the two files when calibrating
    code, err = cli(evaluate, capsys, "--mode", "e1", "--dev_scores", test, "--test_scores", dev, "--out", wrong,
                    "--bootstrap", "10")
    assert code == 0, err
    out = root / "e1_test"
    code, err = cli(evaluate, capsys, "--mode", "e1", "--calibration", setup["cal"], "--test_scores", test,
                    "--out", out, "--bootstrap", "10")
    assert code == 0, err   # the right calibration on the same folder works
    err = refused(evaluate, capsys, out, "--mode", "e1", "--calibration", wrong / "calibration.json",
                  "--test_scores", test, "--out", out, "--bootstrap", "10")
    assert f"error: {test} shares episode 'test/mine-dirt-0000' (2 in all) with the dev episodes " \
           f"{wrong / 'calibration.json'} was calibrated on" in err


def test_a_calibration_of_other_weights_is_refused_by_e1_e2_and_audit(setup, evaluate, capsys, monkeypatch):
    root, cal, b, banks = setup["root"], setup["cal"], setup["b"], setup["banks"]
    monkeypatch.setattr(e1_exports, "score_bank", lambda *a, **k: pytest.fail("E1 scored before refusing"))
    monkeypatch.setattr(scoring, "score_bank", lambda *a, **k: pytest.fail("audit scored before refusing"))
    other = f"{cal}: methods.cab/full was calibrated on other weights (sha256 "
    err = refused(evaluate, capsys, setup["e1"], "--mode", "e1", "--calibration", cal, "--test_bank", banks["test"],
                  "--exports", f"[{b}]", "--out", setup["e1"], "--num_threads", "1")
    assert other in err and f"than {b} (sha256 " in err and "recalibrate" in err
    err = refused(evaluate, capsys, root / "e2", "--mode", "e2", "--exports", f"[{b}]", "--calibration", cal,
                  "--switching", "[cd]", "--tasks", "[mine:dirt]", "--episodes_per_task", "1", "--horizon", "8",
                  "--out", root / "e2", "--num_threads", "1")
    assert other in err and str(b) in err
    err = refused(evaluate, capsys, root / "audit", "--mode", "audit", "--export", b, "--bank", banks["test"],
                  "--calibration", cal, "--out", root / "audit", "--num_threads", "1")
    assert other in err and str(b) in err


@pytest.mark.parametrize("field, value, message", [
    ("kernel", "after", "methods.cab/full.rule.kernel is 'after', but the entry's readout is 'full'"),
    ("L", 10000, "methods.cab/full.rule.L is 10000, above 40 (its L_grid)"),
    ("theta", "1.0", "methods.cab/full.rule: field 'theta'"),
    ("H", -1, "methods.cab/full.rule: field 'H'"),
])
def test_a_hand_edited_rule_is_refused_on_load(setup, evaluate, capsys, tmp_path, field, value, message):
    d = json.loads(setup["cal"].read_text())
    d["methods"]["cab/full"]["rule"][field] = value
    edited = tmp_path / "calibration.json"
    edited.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message.replace(".", r"\.").replace("(", r"\(").replace(")", r"\)")):
        CalibrationFile.load(edited)
    if field == "kernel":   # the example: E2 would switch on the after readout with full's theta
        out = tmp_path / "e2"
        err = refused(evaluate, capsys, out, "--mode", "e2", "--exports", f"[{setup['a']}]", "--calibration",
                      edited, "--switching", "[cd]", "--tasks", "[mine:dirt]", "--episodes_per_task", "1",
                      "--horizon", "8", "--out", out, "--num_threads", "1")
        assert err.startswith(f"error: {edited}: {message}")


def test_a_version_2_file_works_from_score_files_and_is_refused_where_weights_are_checked(setup, evaluate, capsys,
                                                                                          tmp_path):
    d = json.loads(setup["cal"].read_text())
    d["version"] = 2
    del d["L_grid"], d["provenance"]
    for entry in d["methods"].values():
        del entry["provenance"]
    old = tmp_path / "v2.json"
    old.write_text(json.dumps(d))
    test = setup["e1"] / "scores_test.jsonl"
    out = tmp_path / "score_files"
    code, err = cli(evaluate, capsys, "--mode", "e1", "--calibration", old, "--test_scores", test, "--out", out,
                    "--bootstrap", "10")
    assert code == 0, err
    assert err.startswith(f"warning: {old} has no provenance (a version-2 file") and "not checked" in err
    new = json.loads((setup["e1"] / "results.json").read_text())["methods"]
    got = json.loads((out / "results.json").read_text())["methods"]
    assert {m: r["test"] for m, r in got.items()} == {m: r["test"] for m, r in new.items()}
    recal = f"{old}: methods.cab/full does not record the weights it was calibrated on (a version-2 file"
    for args in (["--mode", "e1", "--calibration", old, "--test_bank", setup["banks"]["test"],
                  "--exports", f"[{setup['a']}]"],
                 ["--mode", "audit", "--export", setup["a"], "--bank", setup["banks"]["test"], "--calibration", old]):
        folder = tmp_path / args[1]
        err = refused(evaluate, capsys, folder, *args, "--out", folder, "--num_threads", "1")
        assert recal in err and "recalibrate on the dev bank with this export" in err
