"""``model.camera_target_sigma``: Gaussian camera targets over the (pitch, yaw) bin grid (issue 18's bearing lever).

Why these tests: the lever exists to make a wrong-way turn cost more than a near miss, so that ordering is tested
directly; the one-hot loss must stay what it was at sigma 0; masked steps must not reach the loss; and the dev pass
must log the one-hot loss beside the soft one, or rows trained with and without the lever could not be compared.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from conftest import make_batch, tiny_config
from test_training import in_process

from prismatic_cab.models import get_policy
from prismatic_cab.models.heads import grid_gaussian_targets, masked_cross_entropy, masked_soft_cross_entropy
from prismatic_cab.training.distributed import init_distributed

BINS = 21   # the default camera grid: 21 x 21 (pitch, yaw) bins


def cell(pitch_bin: int, yaw_bin: int) -> int:
    return pitch_bin * BINS + yaw_bin


def test_targets_peak_at_the_label_fall_off_by_distance_and_sum_to_one():
    labels = torch.tensor([cell(10, 10), cell(0, 20)])
    q = grid_gaussian_targets(labels, BINS, 1.0)
    assert q.shape == (2, BINS * BINS) and torch.allclose(q.sum(-1), torch.ones(2))
    assert int(q[0].argmax()) == cell(10, 10) and int(q[1].argmax()) == cell(0, 20)   # a corner too
    centre = q[0].view(BINS, BINS)
    assert centre[10, 11] == pytest.approx(float(centre[10, 9])) == pytest.approx(float(centre[11, 10]))  # symmetric
    assert centre[10, 10] > centre[10, 11] > centre[10, 12] > centre[10, 15]                             # by distance
    assert centre[10, 11] / centre[10, 10] == pytest.approx(float(torch.exp(torch.tensor(-0.5))), rel=1e-5)


def test_a_wrong_way_turn_costs_more_than_a_near_miss_and_a_narrow_gaussian_is_the_one_hot_loss():
    label = torch.tensor([cell(10, 14)])           # a turn to one side (yaw bin 14, centre 10)
    mask = torch.ones(1, dtype=torch.bool)

    def loss(predicted: int, sigma: float) -> float:
        logits = torch.full((1, BINS * BINS), -8.0)
        logits[0, predicted] = 8.0
        return float(masked_soft_cross_entropy(logits, grid_gaussian_targets(label, BINS, sigma), mask)[0])

    near, wrong_way = loss(cell(10, 13), 1.5), loss(cell(10, 6), 1.5)
    assert near < wrong_way
    one_hot = lambda predicted: float(masked_cross_entropy(  # noqa: E731
        torch.where(torch.arange(BINS * BINS) == predicted, 8.0, -8.0)[None], label, mask)[0])
    assert one_hot(cell(10, 13)) == pytest.approx(one_hot(cell(10, 6)))   # what the lever changes
    logits = torch.randn(3, BINS * BINS, generator=torch.Generator().manual_seed(0))
    labels, ones = torch.tensor([0, cell(10, 10), BINS * BINS - 1]), torch.ones(3, dtype=torch.bool)
    soft = masked_soft_cross_entropy(logits, grid_gaussian_targets(labels, BINS, 0.05), ones)[0]
    assert float(soft) == pytest.approx(float(masked_cross_entropy(logits, labels, ones)[0]), rel=1e-5)


@pytest.mark.usefixtures("one_torch_thread")
def test_the_policy_trains_on_the_soft_targets_only_where_actions_are_targets():
    cfg = tiny_config("how-off", camera_target_sigma=1.0)
    torch.manual_seed(0)
    policy = get_policy(cfg)
    batch = make_batch(cfg)
    step_mask = batch.step_mask.clone()
    step_mask[:, 3:] = False                                  # the chunk's last steps carry no targets
    batch = replace(batch, step_mask=step_mask)
    out = policy(batch)
    mask = policy.action_targets(batch)
    assert mask.any() and not mask.all()
    parts = policy.loss(out, batch)
    expected = masked_soft_cross_entropy(out.mouse_logits, grid_gaussian_targets(batch.mouse_ids, BINS, 1.0), mask)
    assert torch.allclose(parts.sums["mouse"], expected[0]) and torch.equal(parts.counts["mouse"], expected[1])
    assert not torch.allclose(parts.sums["mouse"], masked_cross_entropy(out.mouse_logits, batch.mouse_ids, mask)[0])
    moved = batch.mouse_ids.clone()
    moved[~mask] = (moved[~mask] + 100) % (BINS * BINS)      # labels of steps that are no action targets
    assert torch.equal(policy.loss(out, replace(batch, mouse_ids=moved)).sums["mouse"], parts.sums["mouse"])
    plain = get_policy(replace(cfg, camera_target_sigma=0.0))
    plain.load_state_dict(policy.state_dict())
    assert torch.allclose(plain.loss(plain(batch), batch).sums["mouse"],
                          masked_cross_entropy(out.mouse_logits, batch.mouse_ids, mask)[0])


def test_the_dev_pass_logs_the_one_hot_camera_loss_beside_the_soft_one(demo_shards, dev_shards, tmp_path):
    soft = in_process(demo_shards, tmp_path / "soft", dev_shards=dev_shards, max_steps=1, dev_examples=12,
                      **{"model.camera_target_sigma": "1.0"})
    dataset, indices = soft.dev.dataset, soft.dev.indices
    batch = soft.dev.collate([dataset[int(i)] for i in indices])
    ctx = init_distributed("cpu", "gloo")
    try:
        record = soft.dev.run(soft.policy, 1)
    finally:
        ctx.teardown()
    with torch.no_grad():
        logits = soft.policy(batch).mouse_logits
    hard_sum, hard_count = masked_cross_entropy(logits, batch.mouse_ids, soft.policy.action_targets(batch))
    assert record["dev_loss_mouse_onehot"] == pytest.approx(float(hard_sum / hard_count), rel=1e-4)
    assert record["dev_loss_mouse"] != pytest.approx(record["dev_loss_mouse_onehot"], rel=1e-3)
    plain = in_process(demo_shards, tmp_path / "plain", dev_shards=dev_shards, max_steps=1, dev_examples=12)
    ctx = init_distributed("cpu", "gloo")
    try:
        assert "dev_loss_mouse_onehot" not in plain.dev.run(plain.policy, 1)
    finally:
        ctx.teardown()
