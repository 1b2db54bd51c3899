"""The policy's structural guarantees, proven by perturbation on the tiny config (not by reading code)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from conftest import COMPLETIONS, make_batch, tiny_config

from prismatic_cab.models import get_policy


def perturb_actions_from(batch, t: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    button, mouse = batch.button_ids.clone(), batch.mouse_ids.clone()
    button[:, t:] = torch.randint(0, 4321, button[:, t:].shape, generator=g)
    mouse[:, t:] = torch.randint(0, 441, mouse[:, t:].shape, generator=g)
    assert not torch.equal(button, batch.button_ids)
    return replace(batch, button_ids=button, mouse_ids=mouse)


@pytest.mark.parametrize("name", list(COMPLETIONS))
def test_no_action_to_phase_leakage(policies, name):
    """Changing the actions of step t and later leaves the completion output of step t bit-identical."""
    policy = policies[name]
    batch = make_batch(policy.cfg)
    with torch.no_grad():
        base = policy(batch).completion
        for t in range(policy.cfg.chunk_len):
            out = policy(perturb_actions_from(batch, t)).completion
            assert torch.equal(out[:, : t + 1], base[:, : t + 1]), f"step {t} completion depends on its actions"
            if t + 1 < policy.cfg.chunk_len:  # ...while later steps do see earlier actions (history)
                assert not torch.equal(out[:, t + 1:], base[:, t + 1:])


def other_bpt_inputs(batch):
    return replace(batch, bpt_ids=(batch.bpt_ids + 7) % 20)


def test_how_off_actions_never_see_bpt_identity(policies):
    policy = policies["how-off"]
    batch = make_batch(policy.cfg)
    with torch.no_grad():
        a, b = policy(batch), policy(other_bpt_inputs(batch))
    assert torch.equal(a.button_logits, b.button_logits)
    assert torch.equal(a.mouse_logits, b.mouse_logits)
    assert torch.equal(a.completion, b.completion)
    assert not hasattr(policy.suffix_embed, "bpt")  # no BPT table exists at all


def test_how_on_actions_are_conditioned_on_bpt(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg)
    with torch.no_grad():
        a, b = policy(batch), policy(other_bpt_inputs(batch))
    assert not torch.equal(a.button_logits[:, 0], b.button_logits[:, 0])  # same-step phase -> action
    assert not torch.equal(a.mouse_logits[:, 0], b.mouse_logits[:, 0])
    assert torch.equal(a.completion[:, 0], b.completion[:, 0])  # p_0 is computed before any BPT input


def test_action_mask_drops_only_the_action_targets_it_masks(policies):
    """data.post_event_actions false masks action targets (action_mask) while the completion targets stay."""
    policy = policies["how-on"]
    batch = make_batch(policy.cfg)
    acts = batch.action_mask.clone()
    acts[:, 2:] = False  # e.g. the steps after t*
    masked = replace(batch, action_mask=acts)
    scrambled = perturb_actions_from(masked, 2)
    a, b, full = (policy.loss(policy(x), x) for x in (masked, scrambled, batch))
    assert int(a.counts["button"]) == int(a.counts["mouse"]) == 2 * batch.batch_size
    assert int(a.counts["bpt"]) == int(full.counts["bpt"]) == batch.step_mask.numel()
    assert torch.equal(a.sums["button"], b.sums["button"]) and torch.equal(a.sums["mouse"], b.sums["mouse"])
    assert float(policy.target_count(masked)) == float(a.total_count())


@pytest.mark.parametrize("name", ["binary", "hazard", "progress", "signed-distance"])
def test_baseline_actions_are_never_conditioned_on_completion(policies, name):
    policy = policies[name]
    batch = make_batch(policy.cfg)
    with torch.no_grad():
        a, b = policy(batch), policy(other_bpt_inputs(batch))
    assert torch.equal(a.button_logits, b.button_logits) and torch.equal(a.completion, b.completion)


def test_frozen_parameters_get_no_gradient_and_trainable_ones_do():
    policy = get_policy(tiny_config("how-on"))
    loss = policy.loss(policy(make_batch(policy.cfg)), make_batch(policy.cfg)).mean()
    loss.backward()
    groups = policy.module_groups()
    for name in ("vision_tower", "text_embedding"):
        for p in groups[name].parameters():
            assert not p.requires_grad and p.grad is None, name
    assert not policy.vlm.lm_head.weight.requires_grad
    for name in ("projector", "decoder_layers", "final_norm", "suffix_embeddings", "completion_head",
                 "button_head", "mouse_head"):
        params = list(groups[name].parameters())
        assert params and all(p.requires_grad for p in params), name
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in params), name


def test_training_step_leaves_text_embedding_and_head_unchanged():
    policy = get_policy(tiny_config("how-on"))
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-2)
    for seed in range(2):
        batch = make_batch(policy.cfg, seed=seed)
        opt.zero_grad()
        policy.loss(policy(batch), batch).mean().backward()
        opt.step()
    after = policy.state_dict()
    text_keys = [k for k in after if "embed_tokens" in k or k.startswith("vlm.lm_head") or "vision_tower" in k]
    assert text_keys
    for k in text_keys:
        assert torch.equal(before[k], after[k]), k
    changed = [k for k in after if not torch.equal(before[k], after[k])]
    assert any("layers.0" in k for k in changed) and any("button_head" in k for k in changed)


def test_loss_reports_parts_and_ignores_masked_steps(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg)
    parts = policy.loss(policy(batch), batch)
    assert set(parts.sums) == {"bpt", "button", "mouse"}
    assert all(int(c) == batch.step_mask.numel() for c in parts.counts.values())
    torch.testing.assert_close(parts.mean(), sum(parts.sums.values()) / sum(parts.counts.values()))

    mask = batch.step_mask.clone()
    mask[:, 3:] = False  # e.g. the chunk runs past the end of its segment
    truncated = replace(batch, step_mask=mask)
    scrambled = perturb_actions_from(truncated, 3)
    scrambled = replace(scrambled, bpt_ids=torch.where(mask, scrambled.bpt_ids, 0))
    a, b = policy.loss(policy(truncated), truncated), policy.loss(policy(scrambled), scrambled)
    assert int(a.counts["button"]) == 3 * batch.batch_size
    for k in a.sums:  # whatever sits at masked steps cannot change the loss
        assert torch.equal(a.sums[k], b.sums[k]), k


@pytest.mark.parametrize("name", ["binary", "hazard", "progress", "signed-distance"])
def test_baseline_losses(policies, name):
    policy = policies[name]
    batch = make_batch(policy.cfg)
    parts = policy.loss(policy(batch), batch)
    assert set(parts.sums) == {"completion", "button", "mouse"}
    n_pre_event = int((batch.event_offset <= 0).sum())
    expected_count = n_pre_event if name in ("hazard", "progress") else batch.step_mask.numel()
    assert int(parts.counts["completion"]) == expected_count
    assert torch.isfinite(parts.mean())


def test_text_padding_does_not_change_outputs(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg, batch_size=2, instructions=("Mine a log.", "Smelt an iron ingot, then stop."))
    assert not batch.text_mask.all()  # sample 0 is padded
    single = replace(batch, **{k: getattr(batch, k)[:1] for k in
                               ("frames", "bpt_ids", "button_ids", "mouse_ids", "event_offset", "step_mask",
                                "action_mask")},
                     text_ids=batch.text_ids[:1, : int(batch.text_mask[0].sum())],
                     text_mask=batch.text_mask[:1, : int(batch.text_mask[0].sum())])
    with torch.no_grad():
        padded, alone = policy(batch), policy(single)
    torch.testing.assert_close(padded.completion[:1], alone.completion, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(padded.button_logits[:1], alone.button_logits, atol=1e-5, rtol=1e-5)


def test_tiny_init_is_a_pure_function_of_the_seed():
    a = get_policy(tiny_config("how-on")).state_dict()
    torch.manual_seed(123)  # the global RNG must not matter
    b = get_policy(tiny_config("how-on")).state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    c = get_policy(tiny_config("how-on", backbone=replace(tiny_config().backbone, init_seed=1))).state_dict()
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_bad_frames_are_refused(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg)
    with pytest.raises(ValueError, match="num_frames"):
        policy(replace(batch, frames=batch.frames[:, :3]))
    with pytest.raises(ValueError, match="uint8"):
        policy(replace(batch, frames=batch.frames[:, :, :100]))
