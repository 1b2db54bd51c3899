"""Suffix embeddings: separate tables for BPT, button and mouse tokens, never the text vocabulary.

How-OFF and the baselines build *no* BPT table at all: their PHASE slots carry one learned
placeholder vector, so no action prediction can see a BPT identity, by construction, while the
slot keeps its place (and readout role) in the layout. Vectors are scaled by sqrt(hidden) like
Gemma's text embeddings, so new tokens start at the same magnitude as text tokens.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from prismatic_cab.models.layout import Segment


class SuffixEmbedding(nn.Module):
    def __init__(self, hidden_size: int, num_buttons: int, num_mouse: int, num_bpt: int | None) -> None:
        super().__init__()
        self.scale = math.sqrt(hidden_size)
        self.start = nn.Parameter(torch.empty(1, hidden_size))
        self.button = nn.Embedding(num_buttons, hidden_size)
        self.mouse = nn.Embedding(num_mouse, hidden_size)
        self.conditions_on_bpt = num_bpt is not None
        if self.conditions_on_bpt:
            self.bpt = nn.Embedding(num_bpt, hidden_size)
        else:
            self.phase_placeholder = nn.Parameter(torch.empty(1, hidden_size))
        for p in self.parameters():
            nn.init.normal_(p, std=0.02)

    def forward(self, segments: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        """(S,) segment ids of the suffix and (B, S) per-vocabulary ids -> (B, S, hidden)."""
        batch, length = ids.shape
        out = self.start.new_zeros(batch, length, self.start.shape[-1])
        segments = segments.to(ids.device)
        for seg in (Segment.START, Segment.PHASE, Segment.BUTTON, Segment.MOUSE):
            pos = torch.nonzero(segments == int(seg)).flatten()
            if pos.numel():
                out[:, pos] = self._lookup(seg, ids[:, pos])
        return out * self.scale

    def _lookup(self, seg: Segment, ids: torch.Tensor) -> torch.Tensor:
        if seg == Segment.START:
            return self.start.expand(*ids.shape, -1)
        if seg == Segment.BUTTON:
            return self.button(ids)
        if seg == Segment.MOUSE:
            return self.mouse(ids)
        if self.conditions_on_bpt:
            return self.bpt(ids)
        return self.phase_placeholder.expand(*ids.shape, -1)
