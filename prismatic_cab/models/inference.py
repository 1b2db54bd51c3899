"""Chunked inference with a KV cache: BPT posterior first, then (How-ON) a sampled BPT token, then actions.

The prefix is encoded once; the suffix is decoded one token at a time in the order of the same
``SuffixLayout`` that training uses, so the logits equal a teacher-forced forward pass over the
sampled tokens (tested). ``greedy`` takes the argmax of every token (the button token's mode is the
button head's own, ``CaBPolicy.button_mode``); ``greedy_actions`` only of the
button/mouse tokens, so CaB-How still *samples* its BPT token (the paper's inference) while the actions
are decoded at their mode (behaviour-cloned camera labels carry the expert's own jitter; issue 18).
"""

from __future__ import annotations

import torch
from transformers import DynamicCache

from prismatic_cab.models.attention import positions_from_valid
from prismatic_cab.models.batch import Prediction
from prismatic_cab.models.layout import Readout, Segment


def sample_ids(logits: torch.Tensor, temperature: float, greedy: bool, generator: torch.Generator | None,
               mode=None):
    """A draw at ``temperature``, or the mode (``mode(logits)``, default the argmax) when greedy."""
    if greedy or temperature <= 0:
        return logits.argmax(-1) if mode is None else mode(logits)
    probs = (logits.float() / temperature).softmax(-1)
    return torch.multinomial(probs, 1, generator=generator).squeeze(-1)


def predict(policy, frames: torch.Tensor, text_ids: torch.Tensor, text_mask: torch.Tensor, *,
            chunk_len: int | None = None, temperature: float = 1.0, greedy: bool = False,
            greedy_actions: bool = False, generator: torch.Generator | None = None) -> Prediction:
    chunk_len = chunk_len or policy.cfg.inference_chunk_len
    layout = policy.layout(chunk_len)
    prefix, segments = policy.embed_prefix(frames, text_ids, text_mask)
    batch, device = prefix.shape[0], prefix.device
    cache = DynamicCache(config=policy.decoder.config)
    key_valid = segments != int(Segment.PAD)
    policy.decode_step(prefix, segments, cache, positions_from_valid(key_valid))
    next_position = key_valid.sum(1, keepdim=True) + 1
    action_greedy = greedy or greedy_actions

    ids = {seg: torch.zeros(batch, chunk_len, dtype=torch.long, device=device)
           for seg in (Segment.PHASE, Segment.BUTTON, Segment.MOUSE)}
    completion, button_logits, mouse_logits = [None] * chunk_len, [None] * chunk_len, [None] * chunk_len
    for pos in range(layout.length):
        readout, target_step = Readout(int(layout.readouts[pos])), int(layout.readout_steps[pos])
        if readout == Readout.NONE:
            continue  # the chunk's last token predicts nothing
        seg, step = Segment(int(layout.segments[pos])), int(layout.steps[pos])
        token = ids[seg][:, step] if seg in ids else torch.zeros(batch, dtype=torch.long, device=device)
        embed = policy.suffix_embed(layout.segments[pos:pos + 1], token[:, None]).to(prefix.dtype)
        key_valid = torch.cat([key_valid, torch.ones(batch, 1, dtype=torch.bool, device=device)], 1)
        hidden = policy.decode_step(embed, None, cache, next_position, key_valid)[:, 0]
        next_position = next_position + 1
        if readout == Readout.COMPLETION:
            completion[target_step] = policy.completion_head(hidden)
            if policy.is_bpt:
                ids[Segment.PHASE][:, target_step] = sample_ids(completion[target_step], temperature, greedy, generator)
        elif readout == Readout.BUTTON:
            button_logits[target_step] = policy.button_head(hidden)
            ids[Segment.BUTTON][:, target_step] = sample_ids(button_logits[target_step], temperature, action_greedy,
                                                                 generator, mode=policy.button_mode)
        else:
            mouse_logits[target_step] = policy.mouse_head(hidden)
            ids[Segment.MOUSE][:, target_step] = sample_ids(mouse_logits[target_step], temperature, action_greedy,
                                                                generator)

    completion_t = torch.stack(completion, 1)
    posterior = completion_t.float().softmax(-1) if policy.is_bpt else completion_t
    return Prediction(
        completion=posterior,
        completion_score=policy.completion_score(completion_t),
        bpt_ids=ids[Segment.PHASE] if policy.is_bpt else None,
        button_ids=ids[Segment.BUTTON],
        mouse_ids=ids[Segment.MOUSE],
        button_logits=torch.stack(button_logits, 1),
        mouse_logits=torch.stack(mouse_logits, 1),
    )
