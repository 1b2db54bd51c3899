"""The token layout of one policy call, as explicit segment-type and readout tables.

Sequence = prefix (F frames x N vision tokens, then the instruction) + suffix:
``START, (PHASE_0, BUTTON_0, MOUSE_0), ..., (PHASE_{C-1}, BUTTON_{C-1}, MOUSE_{C-1})``.
Each suffix position's hidden state predicts the *next* token, so the tables say, per position,
which head reads it out and for which step: START and MOUSE_{t-1} read out the completion of
step t (BPT or a baseline scalar), PHASE_t reads out BUTTON_t and BUTTON_t reads out MOUSE_t
(the ordered factorisation y -> button -> mouse). Losses and inference gather by these tables,
never by counting from the end of a sequence.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import torch


class Segment(enum.IntEnum):
    """Segment type id of every position (0 = padding)."""

    PAD = 0
    IMAGE = 1
    TEXT = 2
    START = 3
    PHASE = 4
    BUTTON = 5
    MOUSE = 6


class Readout(enum.IntEnum):
    """Which head reads a position's hidden state."""

    NONE = 0
    COMPLETION = 1
    BUTTON = 2
    MOUSE = 3


#: Per step, the token order of the suffix and the readout each token's hidden state feeds.
_STEP_TOKENS = (Segment.PHASE, Segment.BUTTON, Segment.MOUSE)
_NEXT_READOUT = {Segment.START: Readout.COMPLETION, Segment.PHASE: Readout.BUTTON,
                 Segment.BUTTON: Readout.MOUSE, Segment.MOUSE: Readout.COMPLETION}


@dataclass(frozen=True)
class SuffixLayout:
    """Tables for a chunk of ``chunk_len`` steps; all are int64 tensors of shape (S,) with S = 1 + 3C."""

    chunk_len: int
    segments: torch.Tensor   # Segment id of each suffix position
    steps: torch.Tensor      # chunk step a token belongs to (-1 for START)
    readouts: torch.Tensor   # Readout id of each position's hidden state
    readout_steps: torch.Tensor  # step whose target that readout predicts (-1 for none)

    @classmethod
    def build(cls, chunk_len: int) -> SuffixLayout:
        if chunk_len < 1:
            raise ValueError(f"chunk_len must be >= 1, got {chunk_len}")
        segments, steps = [Segment.START], [-1]
        for t in range(chunk_len):
            segments += list(_STEP_TOKENS)
            steps += [t] * len(_STEP_TOKENS)
        readouts, readout_steps = [], []
        for seg, step in zip(segments, steps):
            kind = _NEXT_READOUT[seg]
            target_step = step + 1 if kind == Readout.COMPLETION else step
            if target_step >= chunk_len:  # the last MOUSE predicts nothing inside this chunk
                kind, target_step = Readout.NONE, -1
            readouts.append(kind)
            readout_steps.append(target_step)
        as_long = lambda xs: torch.tensor([int(x) for x in xs], dtype=torch.long)  # noqa: E731
        return cls(chunk_len, as_long(segments), as_long(steps), as_long(readouts), as_long(readout_steps))

    @property
    def length(self) -> int:
        return int(self.segments.numel())

    def positions(self, readout: Readout) -> torch.Tensor:
        """Suffix positions read out by ``readout``, ordered by the step they predict (C,)."""
        pos = torch.nonzero(self.readouts == int(readout)).flatten()
        order = torch.argsort(self.readout_steps[pos])
        return pos[order]

    def token_ids(self, bpt_ids: torch.Tensor, button_ids: torch.Tensor, mouse_ids: torch.Tensor) -> torch.Tensor:
        """(B, S) ids: each position holds the id of its own vocabulary (START holds 0)."""
        batch = bpt_ids.shape[0]
        ids = torch.zeros((batch, self.length), dtype=torch.long, device=bpt_ids.device)
        for seg, source in ((Segment.PHASE, bpt_ids), (Segment.BUTTON, button_ids), (Segment.MOUSE, mouse_ids)):
            pos = torch.nonzero(self.segments == int(seg)).flatten().to(bpt_ids.device)
            ids[:, pos] = source[:, self.steps[pos].to(bpt_ids.device)]
        return ids
