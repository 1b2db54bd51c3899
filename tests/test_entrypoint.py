"""``eval.app.entrypoint.run_evaluation`` directly (no subprocess, no model): E1 from score files writes its
files and the config beside them, a refused E1 leaves the folder as it was, E2's results are written from its
summary, and the audit refuses a run without a frozen rule."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.app import entrypoint
from prismatic_cab.eval.app.config import EvaluateConfig
from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores


def score_file(path, split: str, n: int = 6):
    """A detector whose score jumps at t*: episodes with an event at 20 and episodes without one."""
    records = []
    for i in range(n):
        t_star = 20 if i % 2 == 0 else None
        scores = np.full(40, 0.1)
        if t_star is not None:
            scores[t_star:] = 0.9
        records.append(ScoreRecord("jump", f"{split}-{i}", "mine:oak_log", t_star, scores))
    return write_scores(path, records)


def e1_config(tmp_path, **kw) -> EvaluateConfig:
    return EvaluateConfig(mode="e1", out=str(tmp_path / "e1"), dev_scores=str(score_file(tmp_path / "d.jsonl", "dev")),
                          test_scores=str(score_file(tmp_path / "t.jsonl", "test")), bootstrap=20, L_grid=[1, 2],
                          **kw)


def test_e1_from_score_files_writes_results_calibration_and_its_config(tmp_path):
    cfg = e1_config(tmp_path)
    summary = entrypoint.run_evaluation(cfg)
    out = tmp_path / "e1"
    assert summary["mode"] == "e1" and set(summary["methods"]) == {"jump"}
    assert summary["calibration"] == str(out / "calibration.json") and summary["speed"] == {}
    for name in ("results.json", "table.md", "calibration.json"):
        assert (out / name).is_file(), name
    assert json.loads((out / "evaluate_config_e1.json").read_text())["test_scores"] == cfg.test_scores
    assert not (out / "scores_test.jsonl").exists() and not (out / "speed.json").exists()   # no exports scored


def test_a_refused_e1_leaves_the_folder_as_it_was(tmp_path):
    entrypoint.run_evaluation(e1_config(tmp_path))
    out = tmp_path / "e1"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ValueError, match="recalibrate"):
        entrypoint.run_evaluation(e1_config(tmp_path, seed=1))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_e2_writes_results_table_and_speed_from_its_summary(tmp_path, monkeypatch):
    from prismatic_cab.eval.closed_loop import e2, e2_metrics

    calls = {}

    def fake_run_e2(exports, out, **kw):
        calls["run"] = (exports, kw["switching"], kw["horizon"])
        return [{"export": "cab", "how_on": 1}], {"env_steps": 3}

    def fake_summary(records, bootstrap, seed, how):
        calls["summary"] = (len(records), bootstrap, seed, how)
        return {"entries": [{"row": 1}], "table_md": "| row |\n"}

    monkeypatch.setattr(e2, "run_e2", fake_run_e2)
    monkeypatch.setattr(e2_metrics, "summarize_e2", fake_summary)
    cfg = EvaluateConfig(mode="e2", out=str(tmp_path / "e2"), exports=["runs/cab/export"], bootstrap=5, seed=3)
    summary = entrypoint.run_evaluation(cfg)
    out = tmp_path / "e2"
    assert calls == {"run": (["runs/cab/export"], ["fs", "cd"], None), "summary": (1, 5, 3, {"cab": True})}
    assert json.loads((out / "results.json").read_text()) == {"entries": [{"row": 1}]}
    assert (out / "table.md").read_text() == "| row |\n"
    assert json.loads((out / "speed.json").read_text()) == {"e2": {"env_steps": 3}}
    assert summary["episodes"] == 1 and (out / "evaluate_config_e2.json").is_file()


def test_the_audit_needs_a_frozen_rule_before_scoring(tmp_path, monkeypatch):
    from prismatic_cab.eval.detection import bank as bank_module
    from prismatic_cab.eval.exported import policy as policy_module

    class Bpt:
        is_bpt, head, name = True, "bpt", "cab"

        def method_names(self, readouts):
            return [f"cab/{r}" for r in readouts]

    episodes = [type("E", (), {"recording": "r0"})()]
    monkeypatch.setattr(policy_module.EvalPolicy, "load", staticmethod(lambda export, name: Bpt()))
    monkeypatch.setattr(bank_module.Bank, "load", staticmethod(lambda path: type("B", (), {"episodes": episodes})()))
    cfg = EvaluateConfig(mode="audit", out=str(tmp_path / "a"), export="x", bank="y")
    with pytest.raises(ValueError, match="--calibration is needed"):
        entrypoint.run_evaluation(cfg)
    with pytest.raises(ValueError, match=r"episodes: \['nope'\] are not in y/bank.json"):
        entrypoint.run_evaluation(EvaluateConfig(mode="audit", out=str(tmp_path / "a"), export="x", bank="y",
                                                 episodes=["nope"]))
    assert not (tmp_path / "a" / "evaluate_config_audit.json").exists()
