"""``e1``: calibrate on dev, evaluate frozen rules on test, results.json / table.md, and the refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.e1 import evaluate_e1, method_defaults, run_e1
from prismatic_cab.eval.core.scores_io import ScoreRecord


def synthetic_records(split, n_per_task=6, seed=0):
    rng = np.random.default_rng(seed)
    tasks = ["craft:stick", "combat:cow", "mine:oak_log", "smelt:glass"]
    out = []
    for task in tasks:
        for i in range(n_per_task):
            T = 120
            t_star = int(rng.integers(20, 80)) if i % 3 else None
            base = rng.random(T) * 0.2
            good, bad = base.copy(), base.copy()
            if t_star is not None:
                good[t_star - 2:t_star + 3] = 3.0
                bad[t_star + 30 if task == "mine:oak_log" else t_star] = 3.0  # late on one group
            else:
                bad[50] = 3.0  # false completions
            ep = f"{split}-{task}-{i}"
            out += [ScoreRecord("cab/full", ep, task, t_star, good), ScoreRecord("binary", ep, task, t_star, bad)]
    return out


def test_run_e1_writes_results_table_and_frozen_calibration(tmp_path):
    res = run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=200, seed=0)
    assert {p.name for p in tmp_path.iterdir()} == {"calibration.json", "results.json", "table.md"}
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["reference"] == "cab/full" and set(saved["methods"]) == {"cab/full", "binary"}
    cab = saved["methods"]["cab/full"]
    assert set(cab) == {"calibration", "dev", "test", "ci"}
    assert set(cab["test"]) == {"tp", "fn", "fp", "tn", "precision", "recall", "f1", "false_completion",
                                "group_f1", "r_worst", "oneshot", "step_auroc", "step_ap", "step_base_rate"}
    assert cab["test"]["f1"] == 1.0 and cab["test"]["r_worst"] == 0.0
    assert set(cab["test"]["group_f1"]) == {"craft", "combat", "mine", "smelt"}
    binary = saved["methods"]["binary"]["test"]
    assert binary["group_f1"]["mine"] < 1.0 and binary["r_worst"] > 0.0
    for lo, hi in (v for k, v in cab["ci"].items() if k != "group_f1"):
        assert 0.0 <= lo <= hi <= 1.0
    assert set(cab["ci"]) >= {"oneshot_f1", "step_auroc", "step_ap"}
    assert saved["paired"]["cab/full - binary"]["f1"]["diff"] > 0
    table = (tmp_path / "table.md").read_text()
    assert "| cab/full | **100.0 ± 0.0** |" in table and "F1 (Cr/Co/Mi/Sm)" in table and "cab/full - binary" in table
    cal = CalibrationFile.load(tmp_path / "calibration.json")
    assert cal.entry("binary").head == "binary" and cal.entry("cab/full").readout == "full"
    assert cab["calibration"] == cal.entry("cab/full").rule.to_json() == res["methods"]["cab/full"]["calibration"]
    # a second run refuses to overwrite the frozen calibration; test data is evaluated with it instead
    with pytest.raises(FileExistsError, match="frozen calibration"):
        run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=10)
    again = evaluate_e1(synthetic_records("test", seed=1), tmp_path / "calibration.json", bootstrap=200, seed=0)
    assert again["methods"] == res["methods"]


def test_evaluate_e1_refuses_rules_of_another_method_or_K(tmp_path):
    run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=10,
           method_info={"cab/full": {"K": 20}})
    test = synthetic_records("test", seed=1)
    with pytest.raises(ValueError, match=r"methods\.cab/full\.K' is 20 .* K = 40"):
        evaluate_e1(test, tmp_path / "calibration.json", bootstrap=10, method_info={"cab/full": {"K": 40}})
    renamed = [ScoreRecord("hazard", r.episode, r.task, r.t_star, r.scores) for r in test if r.method == "binary"]
    with pytest.raises(KeyError, match="no rule for method 'hazard'"):
        evaluate_e1(renamed, tmp_path / "calibration.json", bootstrap=10)


def test_e1_refuses_shared_or_misaligned_banks(tmp_path):
    dev = synthetic_records("dev")
    with pytest.raises(ValueError, match="share episode ids"):
        run_e1(dev, dev, tmp_path / "a", bootstrap=10)
    test = [r for r in synthetic_records("test") if not (r.method == "binary" and r.episode.endswith("-0"))]
    with pytest.raises(ValueError, match="same episodes"):
        run_e1(dev, test, tmp_path / "b", bootstrap=10)


def test_method_defaults_from_names():
    assert method_defaults("cab_tiny/after") == {"head": "bpt", "kernel": "after", "readout": "after", "K": None}
    assert method_defaults("baseline_signed-distance")["head"] == "score"
    assert method_defaults("signed-distance")["kernel"] == "signed_distance"
    assert method_defaults("runs/x/hazard")["head"] == "hazard"
    assert method_defaults("my_detector")["kernel"] == "score"


def test_event_only_bank_writes_strict_json(tmp_path):
    recs = [r for r in synthetic_records("dev") if r.t_star is not None]
    test = [r for r in synthetic_records("test", seed=1) if r.t_star is not None]
    res = run_e1(recs, test, tmp_path, bootstrap=20)
    def no_nan(token):
        raise AssertionError(f"non-standard JSON constant {token}")
    saved = json.loads((tmp_path / "results.json").read_text(), parse_constant=no_nan)
    json.loads((tmp_path / "calibration.json").read_text(), parse_constant=no_nan)
    assert saved["methods"]["cab/full"]["test"]["false_completion"] is None
    assert res["methods"]["cab/full"]["ci"]["false_completion"] == [None, None]
    assert "| n/a |" in (tmp_path / "table.md").read_text()
