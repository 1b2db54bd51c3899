"""KV-cached chunk decoding gives the posteriors/logits of a teacher-forced full forward pass."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from conftest import COMPLETIONS, make_batch


@pytest.mark.parametrize("name", list(COMPLETIONS))
def test_predict_matches_full_forward(policies, name):
    policy = policies[name]
    batch = make_batch(policy.cfg, batch_size=2, instructions=("Mine a log.", "Hunt a cow in the plains."))
    chunk = policy.cfg.inference_chunk_len
    pred = policy.predict(batch.frames, batch.text_ids, batch.text_mask, generator=torch.Generator().manual_seed(3))
    assert pred.button_ids.shape == pred.mouse_ids.shape == (2, chunk)
    bpt_ids = pred.bpt_ids if pred.bpt_ids is not None else torch.zeros_like(pred.button_ids)
    forced = replace(batch, bpt_ids=bpt_ids, button_ids=pred.button_ids, mouse_ids=pred.mouse_ids,
                     event_offset=batch.event_offset[:, :chunk], step_mask=batch.step_mask[:, :chunk])
    with torch.no_grad():
        full = policy(forced)
    torch.testing.assert_close(pred.button_logits, full.button_logits, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(pred.mouse_logits, full.mouse_logits, atol=2e-5, rtol=1e-5)
    if policy.is_bpt:
        torch.testing.assert_close(pred.completion, full.completion.softmax(-1), atol=2e-6, rtol=1e-5)
        torch.testing.assert_close(pred.posterior.sum(-1), torch.ones(2))
    else:
        torch.testing.assert_close(pred.completion, full.completion, atol=2e-5, rtol=1e-5)
        with pytest.raises(AttributeError):
            _ = pred.posterior
    torch.testing.assert_close(pred.completion_score, policy.completion_score(full.completion), atol=1e-4, rtol=1e-5)


def test_greedy_decoding_is_deterministic_and_sampling_is_seeded(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg)
    args = (batch.frames, batch.text_ids, batch.text_mask)
    g1, g2 = policy.predict(*args, greedy=True), policy.predict(*args, greedy=True)
    assert torch.equal(g1.button_ids, g2.button_ids) and torch.equal(g1.bpt_ids, g2.bpt_ids)
    assert torch.equal(g1.button_ids, g1.button_logits.argmax(-1))
    s1 = policy.predict(*args, generator=torch.Generator().manual_seed(5))
    s2 = policy.predict(*args, generator=torch.Generator().manual_seed(5))
    assert torch.equal(s1.mouse_ids, s2.mouse_ids)


def test_predict_chunk_length_is_configurable(policies):
    policy = policies["how-off"]
    batch = make_batch(policy.cfg)
    pred = policy.predict(batch.frames, batch.text_ids, batch.text_mask, chunk_len=2, greedy=True)
    assert pred.completion.shape == (2, 2, 20) and pred.button_ids.shape == (2, 2)


def test_greedy_actions_take_the_mode_of_the_actions_and_still_sample_the_bpt_token(policies):
    """CaB-How samples its BPT token (the paper's inference) while the actions may be decoded at their mode."""
    policy = policies["how-on"]
    batch = make_batch(policy.cfg, batch_size=4)
    args = (batch.frames, batch.text_ids, batch.text_mask)
    sampled_phase = []
    for seed in range(4):
        pred = policy.predict(*args, greedy_actions=True, generator=torch.Generator().manual_seed(seed))
        assert torch.equal(pred.button_ids, pred.button_logits.argmax(-1))
        assert torch.equal(pred.mouse_ids, pred.mouse_logits.argmax(-1))
        sampled_phase.append(not torch.equal(pred.bpt_ids, pred.completion.argmax(-1)))
    assert any(sampled_phase), "the BPT token must stay sampled under greedy_actions"
