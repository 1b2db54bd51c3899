"""The factorised button head: joint log-probabilities = per-group softmaxes times an inventory bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from conftest import make_batch, tiny_config

from prismatic_cab.actions.buttons import BUTTON_GROUPS, ENV_BUTTON_KEYS, ButtonCodec
from prismatic_cab.models import get_policy
from prismatic_cab.models.button_heads import FactorisedButtonHead, button_mode

CODEC = ButtonCodec()
WIDTH = sum(CODEC.group_sizes) + 1


def head_with_logits(logits: torch.Tensor) -> tuple[FactorisedButtonHead, torch.Tensor]:
    """A head whose raw outputs on the returned one-hot hidden states are ``logits`` (rows)."""
    head = FactorisedButtonHead(len(logits), CODEC)
    with torch.no_grad():
        head.proj.weight.copy_(logits.T)
    return head, torch.eye(len(logits))


def test_joint_log_probs_are_the_groups_and_the_inventory_bit():
    torch.manual_seed(0)
    raw = torch.randn(4, WIDTH) * 3
    head, hidden = head_with_logits(raw)
    logp = head(hidden)
    assert logp.shape == (4, CODEC.num_classes)
    torch.testing.assert_close(logp.exp().sum(-1), torch.ones(4))
    ids = torch.tensor([0, 17, 2999, CODEC.num_combinations - 1])
    expected = F.logsigmoid(-raw[:, -1]).clone()
    start = 0
    for g, size in enumerate(CODEC.group_sizes):
        choice = torch.from_numpy(CODEC.group_choices(ids.numpy())[:, g])
        expected += raw[:, start:start + size].log_softmax(-1).gather(1, choice[:, None])[:, 0]
        start += size
    torch.testing.assert_close(logp.gather(1, ids[:, None])[:, 0], expected)
    torch.testing.assert_close(logp[:, CODEC.inventory_id], F.logsigmoid(raw[:, -1]))


def test_the_mode_is_per_key_where_the_joint_argmax_is_not():
    """attack at 0.6, the other groups uniform, inventory at 0.05: the per-key mode presses attack alone; the joint
    argmax of the same distribution is the inventory class (no single combination reaches 0.05)."""
    raw = torch.zeros(1, WIDTH)
    groups = [name for name, _ in BUTTON_GROUPS]
    attack = sum(CODEC.group_sizes[:groups.index("attack")])
    raw[0, attack + 1] = float(np.log(0.6 / 0.4))
    raw[0, -1] = float(np.log(0.05 / 0.95))
    head, hidden = head_with_logits(raw)
    logp = head(hidden)
    assert int(logp.argmax(-1)) == CODEC.inventory_id
    keys = CODEC.decode(button_mode(head, logp).numpy())[0]
    assert keys[ENV_BUTTON_KEYS.index("attack")] == 1
    assert keys.sum() == 1  # every other group at its first (tied) option, "none"
    raw[0, -1] = float(np.log(0.55 / 0.45))
    head, hidden = head_with_logits(raw)
    assert int(button_mode(head, head(hidden))) == CODEC.inventory_id
    joint = torch.nn.Linear(1, CODEC.num_classes)
    assert torch.equal(button_mode(joint, logp), logp.argmax(-1))


def test_an_inventory_target_trains_only_the_inventory_logit():
    torch.manual_seed(1)
    head, hidden = head_with_logits(torch.randn(2, WIDTH))
    loss = F.cross_entropy(head(hidden), torch.tensor([CODEC.inventory_id, CODEC.inventory_id]))
    loss.backward()
    grad = head.proj.weight.grad
    assert grad[:-1].abs().max() < 1e-6 < 1e-2 < grad[-1].abs().min()  # zero up to the joint renormalisation


def test_a_factorised_policy_overfits_its_button_targets_and_decodes_them_greedily(one_torch_thread):
    torch.manual_seed(0)
    cfg = tiny_config("how-off", button_head="factorised")
    policy = get_policy(cfg)
    batch = make_batch(cfg, batch_size=2, seed=4)
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=3e-3)
    for _ in range(120):
        parts = policy.loss(policy(batch), batch)
        loss = parts.sums["button"] / parts.counts["button"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.1  # from 9.2 (random ids: every group of every target to learn)
    policy.eval()
    with torch.no_grad():
        out = policy(batch)
    assert torch.equal(policy.button_mode(out.button_logits), batch.button_ids)
    first = policy.predict(batch.frames, batch.text_ids, batch.text_mask, greedy_actions=True)
    assert torch.equal(first.button_ids[:, 0], batch.button_ids[:, 0])  # the decision step needs no fed-back token
    assert torch.equal(first.button_ids, policy.button_mode(first.button_logits))


def test_greedy_decoding_takes_the_per_key_mode():
    """Zero weights: P(inventory) = 1/2, every group uniform -> the joint argmax is inventory, the per-key mode null."""
    policy = get_policy(tiny_config("how-off", button_head="factorised")).eval()
    torch.nn.init.zeros_(policy.button_head.proj.weight)
    batch = make_batch(policy.cfg)
    pred = policy.predict(batch.frames, batch.text_ids, batch.text_mask, greedy_actions=True)
    assert (pred.button_logits.argmax(-1) == CODEC.inventory_id).all()
    assert (pred.button_ids == CODEC.null_id).all()


def test_the_default_is_the_joint_head_and_an_unknown_kind_is_refused():
    assert isinstance(get_policy(tiny_config("binary")).button_head, torch.nn.Linear)
    with pytest.raises(ValueError, match="model.button_head"):
        tiny_config("binary", button_head="per_key")
