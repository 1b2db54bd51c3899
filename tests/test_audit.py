"""``eval.app.audit`` directly (no subprocess): phase masses, the per-episode audit's numbers and plot, the
reliability table and its ECE, the jsonl writer."""

from __future__ import annotations

import json

import numpy as np

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.eval.app.audit import episode_audit, phase_masses, reliability, reliability_plot, write_jsonl
from prismatic_cab.eval.core.switching import SwitchRule, triggers

VOCAB = BPTVocab(K=6)   # |Y| = 6: Before[2], Before[1], Hit, After[1], After[2], OW


def one_hot(ids: list[int]) -> np.ndarray:
    return np.eye(VOCAB.size)[ids]


def test_phase_masses_split_the_posterior_by_phase():
    masses = phase_masses(one_hot([0, 1, 2, 3, 4, 5]), VOCAB)
    assert list(masses) == ["Before", "Hit", "After", "OW"]
    assert masses["Before"].tolist() == [1, 1, 0, 0, 0, 0]
    assert masses["Hit"].tolist() == [0, 0, 1, 0, 0, 0]
    assert masses["After"].tolist() == [0, 0, 0, 1, 1, 0]
    assert masses["OW"].tolist() == [0, 0, 0, 0, 0, 1]


def test_episode_audit_writes_its_plot_and_the_rules_triggers(tmp_path):
    scores = np.array([0.1, 0.2, 0.9, 0.95, 0.1, 0.99])
    rule = SwitchRule(theta=0.5, L=1, kernel="full")
    line = episode_audit(one_hot([5, 5, 2, 2, 5, 3]), VOCAB, rule, scores, 3, "ep0", tmp_path / "ep0.png")
    assert (tmp_path / "ep0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fired = np.nonzero(triggers(scores, rule))[0].tolist()
    assert line["triggers"] == fired and line["first_trigger"] == fired[0] == 2
    assert line["t_star"] == 3 and line["scores"] == scores.tolist() and line["episode"] == "ep0"
    quiet = episode_audit(one_hot([5] * 6), VOCAB, SwitchRule(theta=2.0, L=1, kernel="full"), scores, None,
                          "ep1", tmp_path / "ep1.png", heatmap=True)
    assert quiet["first_trigger"] is None and quiet["triggers"] == []


def test_reliability_bins_predicted_against_observed_in_window_mass(tmp_path):
    # t* = 2, K = 6: steps 0..7 are in window (|t - t*| <= 5), steps 8, 9 are not
    post = np.zeros((10, VOCAB.size))
    post[:, VOCAB.ow_id] = [0.05] * 8 + [0.95, 0.95]   # predicted in-window mass 0.95 in window, 0.05 outside
    post[:, 0] = 1.0 - post[:, VOCAB.ow_id]
    table = reliability([post, one_hot([5] * 4)], [2, None], VOCAB, bins=10)
    assert table["steps"] == 14
    by_bin = {r["lo"]: r for r in table["bins"] if r["n"]}
    assert sorted(by_bin) == [0.0, 0.9]
    assert by_bin[0.9]["n"] == 8 and by_bin[0.9]["observed"] == 1.0
    assert by_bin[0.0]["n"] == 6 and by_bin[0.0]["observed"] == 0.0     # 2 late steps + 4 of a no-event episode
    expected_ece = (8 * abs(0.95 - 1.0) + 2 * 0.05 + 4 * 0.0) / 14
    assert abs(table["ece"] - expected_ece) < 1e-12
    assert reliability_plot(table, tmp_path / "r.png", "t").read_bytes()[:4] == b"\x89PNG"


def test_write_jsonl_writes_one_line_per_row(tmp_path):
    path = write_jsonl(tmp_path / "audit.jsonl", [{"a": 1}, {"b": None}])
    assert [json.loads(line) for line in path.read_text().splitlines()] == [{"a": 1}, {"b": None}]
    assert path.read_text().endswith("\n")
