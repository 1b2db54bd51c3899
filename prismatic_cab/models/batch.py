"""The model's batch and outputs: integer token ids end to end, explicit step masks, per-part loss sums."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch


@dataclass
class PolicyBatch:
    """One training/eval batch (B examples, F frames, C chunk steps)."""

    frames: torch.Tensor        # uint8 (B, F, H, W, 3): the F most recent RGB frames, oldest first
    text_ids: torch.Tensor      # int64 (B, T): <bos> instruction \n, right-padded
    text_mask: torch.Tensor     # bool (B, T): real instruction tokens
    bpt_ids: torch.Tensor       # int64 (B, C): BPT labels y_t (also the teacher-forced How-ON condition)
    button_ids: torch.Tensor    # int64 (B, C): button tokens a_t^btn
    mouse_ids: torch.Tensor     # int64 (B, C): mouse tokens a_t^mouse
    event_offset: torch.Tensor  # int64 (B, C): d = t - t* (NO_EVENT if the episode has none)
    step_mask: torch.Tensor     # bool (B, C): steps that carry targets (False past a segment end)
    action_mask: torch.Tensor   # bool (B, C): of those, the steps whose actions are trained (a data flag may drop some)

    def to(self, device: torch.device | str) -> PolicyBatch:
        return replace(self, **{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    @property
    def batch_size(self) -> int:
        return int(self.frames.shape[0])

    @property
    def chunk_len(self) -> int:
        return int(self.bpt_ids.shape[1])


@dataclass
class PolicyOutput:
    completion: torch.Tensor     # (B, C, |Y|) BPT logits, or (B, C) baseline scalars
    button_logits: torch.Tensor  # (B, C, num_buttons)
    mouse_logits: torch.Tensor   # (B, C, num_mouse)


@dataclass
class LossParts:
    """Per-part target sums and counts, so a trainer can normalise by the *global* number of targets."""

    sums: dict[str, torch.Tensor]
    counts: dict[str, torch.Tensor]
    extras: dict[str, torch.Tensor]

    def total_sum(self) -> torch.Tensor:
        return torch.stack(list(self.sums.values())).sum()

    def total_count(self) -> torch.Tensor:
        return torch.stack(list(self.counts.values())).sum()

    def mean(self) -> torch.Tensor:
        """Loss of this batch alone: all target losses summed over all targets."""
        return self.total_sum() / self.total_count().clamp_min(1.0)

    def part_means(self) -> dict[str, float]:
        return {k: float(self.sums[k].detach() / self.counts[k].clamp_min(1.0)) for k in self.sums}


@dataclass
class Prediction:
    """What one policy call returns at inference (C = decoded chunk length)."""

    completion: torch.Tensor        # (B, C, |Y|) BPT posteriors, or (B, C) baseline scalars, per decoded step
    completion_score: torch.Tensor  # (B, C) per-step switching score s_t
    bpt_ids: torch.Tensor | None    # (B, C) sampled BPT tokens (CaB only)
    button_ids: torch.Tensor        # (B, C)
    mouse_ids: torch.Tensor         # (B, C)
    button_logits: torch.Tensor     # (B, C, num_buttons)
    mouse_logits: torch.Tensor      # (B, C, num_mouse)

    @property
    def posterior(self) -> torch.Tensor:
        """p_t(y) of the current step (CaB only): the completion object CaB-When reads."""
        if self.bpt_ids is None:
            raise AttributeError("baseline heads have no BPT posterior; use completion_score")
        return self.completion[:, 0]
