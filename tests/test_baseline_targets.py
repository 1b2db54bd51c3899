"""Baseline targets from one signed distance, and the baselines' switching scores."""

from __future__ import annotations

import torch

from prismatic_cab.completion import NO_EVENT, baseline_targets
from prismatic_cab.conf import ProgressCompletionConfig, SignedDistanceCompletionConfig
from prismatic_cab.models.heads import ProgressHead, SignedDistanceHead


def test_targets_around_the_event():
    d = torch.tensor([[-300, -5, -1, 0, 1, 7, 300]])
    t = baseline_targets(d, horizon=200)
    assert t.done.tolist() == [[0, 0, 0, 1, 1, 1, 1]]
    assert t.hazard_event.tolist() == [[0, 0, 0, 1, 0, 0, 0]]
    assert t.hazard_at_risk.tolist() == [[1, 1, 1, 1, 0, 0, 0]]
    torch.testing.assert_close(t.time_to_event, torch.tensor([[1.0, 5 / 200, 1 / 200, 0, 0, 0, 0]]))
    assert t.time_to_event_mask.tolist() == [[1, 1, 1, 1, 0, 0, 0]]
    torch.testing.assert_close(t.signed_distance, torch.tensor([[-1.0, -5 / 200, -1 / 200, 0, 1 / 200, 7 / 200, 1]]))


def test_no_event_means_far_before():
    t = baseline_targets(torch.full((1, 3), NO_EVENT), horizon=50)
    assert t.done.sum() == 0 and t.hazard_event.sum() == 0 and t.hazard_at_risk.sum() == 3
    assert torch.all(t.time_to_event == 1) and torch.all(t.signed_distance == -1)


def test_regression_scores_peak_at_the_boundary():
    sd = SignedDistanceHead(SignedDistanceCompletionConfig(horizon=200, score_radius=20), hidden_size=8)
    pred = torch.tensor([0.0, 10 / 200, -10 / 200, 30 / 200])
    torch.testing.assert_close(sd.score(pred), torch.tensor([20.0, 10.0, 10.0, 0.0]))
    prog = ProgressHead(ProgressCompletionConfig(horizon=200, score_radius=20), hidden_size=8)
    scores = prog.score(torch.tensor([-0.1, 0.0, 5 / 200, 1.0]))
    torch.testing.assert_close(scores, torch.tensor([20.0, 20.0, 15.0, 0.0]))
