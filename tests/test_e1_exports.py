"""``eval.detection.e1_exports`` directly (no subprocess, no model): the table rows an export contributes and
their identities, and the score records built from its outputs."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from prismatic_cab.eval.detection.e1_exports import _methods, _records
from prismatic_cab.eval.exported.policy import EvalPolicy


class StubPolicy:
    """An export's identity without a model: EvalPolicy's own naming methods over plain attributes."""

    method_names = EvalPolicy.method_names
    score_kind = EvalPolicy.score_kind

    def __init__(self, name: str, head: str, how_on: bool = True) -> None:
        self.name, self.head, self.how_on, self.is_bpt = name, head, how_on, head == "bpt"
        self.bpt_window = 20 if self.is_bpt else None
        self.export_dir, self.weights_sha256 = Path(f"/exports/{name}"), "ab" * 32


def test_a_bpt_export_gives_one_row_per_readout_with_its_identity():
    rows = _methods(StubPolicy("cab", "bpt"), ("full", "before"))
    assert list(rows) == ["cab/full", "cab/before"]
    readout, info = rows["cab/before"]
    assert readout == "before"
    assert info == {"head": "bpt", "K": 20, "readout": "before", "kernel": "before", "how_on": True,
                    "export": "/exports/cab", "weights_sha256": "ab" * 32, "learnable": None}


def test_a_baseline_export_gives_one_row_scored_by_its_head():
    rows = _methods(StubPolicy("binary", "binary", how_on=False), ("full", "before", "after"))
    assert list(rows) == ["binary"]
    readout, info = rows["binary"]
    assert readout == "full" and info["readout"] is None and info["kernel"] == "binary" and info["K"] is None


def test_records_carry_each_episodes_identity_and_its_readout_scores():
    episode = SimpleNamespace(recording="rec-1", task="mine:oak_log", t_star=7)
    seen = []

    def scores(policy, readout, learnable):
        seen.append((policy, readout, learnable))
        return np.array([0.25, 0.5])

    policy = StubPolicy("cab", "bpt")
    [record] = _records("cab/after", [SimpleNamespace(episode=episode, scores=scores)], policy, "after", "L")
    assert (record.method, record.episode, record.task, record.t_star) == ("cab/after", "rec-1", "mine:oak_log", 7)
    assert record.scores.tolist() == [0.25, 0.5] and seen == [(policy, "after", "L")]
