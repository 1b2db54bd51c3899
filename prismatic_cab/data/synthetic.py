"""Synthetic policy batches: random frames and actions with event-derived BPT labels.

Used by the smoke job, the benchmarks and the tests, where only shapes, masks and the label
construction matter. Labels come from the same ``BPTVocab`` and signed distances as real data;
a head that reads no BPT label (``bpt_label_window`` None: the baselines) gets all-zero BPT ids,
which its How-OFF wiring never looks at.
"""

from __future__ import annotations

from typing import Sequence

import torch

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.models.batch import PolicyBatch
from prismatic_cab.models.text import TextTokenizer, pad_instructions

DEFAULT_INSTRUCTIONS = ("Mine an oak log.", "Craft a crafting table.", "Hunt a cow.", "Smelt an iron ingot.")


def synthetic_batch(cfg: ModelConfig, tokenizer: TextTokenizer, batch_size: int = 2, seed: int = 0,
                    t_star: int = 3, instructions: Sequence[str] = DEFAULT_INSTRUCTIONS,
                    chunk_len: int | None = None) -> PolicyBatch:
    """Example i has its event at chunk step ``t_star - 3*i`` (so a batch spans Before/Hit/After)."""
    g = torch.Generator().manual_seed(seed)
    size, chunk = cfg.backbone.image_size, chunk_len or cfg.chunk_len
    text = [tokenizer.encode_instruction(instructions[i % len(instructions)], cfg.max_text_len)
            for i in range(batch_size)]
    text_ids, text_mask = pad_instructions(text, tokenizer.pad_id)
    offsets = torch.arange(chunk)[None, :] - t_star + 3 * torch.arange(batch_size)[:, None]
    window = cfg.completion.bpt_label_window
    bpt_ids = (torch.as_tensor(BPTVocab(window).labels(offsets.numpy())) if window is not None
               else torch.zeros(offsets.shape, dtype=torch.long))
    return PolicyBatch(
        frames=torch.randint(0, 256, (batch_size, cfg.num_frames, size, size, 3), dtype=torch.uint8, generator=g),
        text_ids=text_ids,
        text_mask=text_mask,
        bpt_ids=bpt_ids,
        button_ids=torch.randint(0, 4321, (batch_size, chunk), generator=g),
        mouse_ids=torch.randint(0, 441, (batch_size, chunk), generator=g),
        event_offset=offsets,
        step_mask=torch.ones(batch_size, chunk, dtype=torch.bool),
        action_mask=torch.ones(batch_size, chunk, dtype=torch.bool),
    )
