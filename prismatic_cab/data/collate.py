"""Collation: dataset examples -> the model's ``PolicyBatch`` (right-padded instructions, int64 ids)."""

from __future__ import annotations

import numpy as np
import torch

from prismatic_cab.models.batch import PolicyBatch
from prismatic_cab.models.text import pad_instructions


class Collator:
    def __init__(self, pad_id: int) -> None:
        self.pad_id = pad_id

    def __call__(self, examples: list[dict]) -> PolicyBatch:
        text_ids, text_mask = pad_instructions([e["text_ids"] for e in examples], self.pad_id)
        stack = lambda k, dtype: torch.from_numpy(np.stack([e[k] for e in examples])).to(dtype)
        return PolicyBatch(frames=stack("frames", torch.uint8), text_ids=text_ids, text_mask=text_mask,
                           bpt_ids=stack("bpt_ids", torch.long), button_ids=stack("button_ids", torch.long),
                           mouse_ids=stack("mouse_ids", torch.long), event_offset=stack("event_offset", torch.long),
                           step_mask=stack("step_mask", torch.bool), action_mask=stack("action_mask", torch.bool))
