"""Completion heads: CaB's BPT posterior and the four scalar baselines, each with loss and switching score.

All heads read the same completion readout positions (START / MOUSE_{t-1}, see ``layout``), so the
comparison with CaB differs only in the head. ``score`` is the per-step scalar s_t that the
switching wrapper aggregates over L steps and thresholds with one global theta.
"""

from __future__ import annotations

import abc

import torch
import torch.nn.functional as F
from torch import nn

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.completion.targets import baseline_targets
from prismatic_cab.conf.completion import (
    BinaryCompletionConfig,
    BPTCompletionConfig,
    CompletionConfig,
    HazardCompletionConfig,
    ProgressCompletionConfig,
    SignedDistanceCompletionConfig,
    _RegressionCompletionConfig,
)

Parts = dict[str, tuple[torch.Tensor, torch.Tensor]]  # name -> (sum over targets, number of targets)


def masked_token_losses(logits: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor,
                        label_smoothing: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-token cross-entropies times ``mask`` (logits upcast to fp32), and the mask as floats."""
    ce = F.cross_entropy(logits.float().flatten(0, -2), labels.flatten(), reduction="none",
                         label_smoothing=label_smoothing).view_as(labels)
    mask = mask.to(ce.dtype)
    return ce * mask, mask


def masked_cross_entropy(logits: torch.Tensor, labels: torch.Tensor, mask: torch.Tensor,
                         label_smoothing: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum and count of token cross-entropies over ``mask`` (logits upcast to fp32)."""
    losses, mask = masked_token_losses(logits, labels, mask, label_smoothing)
    return losses.sum(), mask.sum()


def grid_gaussian_targets(labels: torch.Tensor, bins_per_axis: int, sigma: float) -> torch.Tensor:
    """Soft targets over a joint ``row * bins_per_axis + col`` grid id (the camera's (pitch, yaw) token): a 2-D
    Gaussian of sd ``sigma`` bins around each label's cell, renormalised inside the grid; shape (*labels, bins**2).

    Why: a one-hot cross-entropy charges a one-bin miss as much as a turn the wrong way, so the camera head gets no
    signal for the direction of a turn it has not yet got exactly (the Gaussian-smoothed classification targets of
    "Stop Regressing", Farebrother et al. 2024)."""
    cells = torch.arange(bins_per_axis, device=labels.device, dtype=torch.float32)
    row = (labels // bins_per_axis).unsqueeze(-1).float()
    col = (labels % bins_per_axis).unsqueeze(-1).float()
    w_row = torch.exp(-0.5 * ((cells - row) / sigma) ** 2)      # (*labels, bins)
    w_col = torch.exp(-0.5 * ((cells - col) / sigma) ** 2)
    joint = (w_row.unsqueeze(-1) * w_col.unsqueeze(-2)).flatten(-2)
    return joint / joint.sum(-1, keepdim=True)


def masked_soft_cross_entropy(logits: torch.Tensor, targets: torch.Tensor,
                              mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum and count over ``mask`` of the cross-entropy of ``logits`` (upcast to fp32) against soft ``targets``."""
    ce = -(targets * torch.log_softmax(logits.float(), -1)).sum(-1)
    mask = mask.to(ce.dtype)
    return (ce * mask).sum(), mask.sum()


def bpt_position_extras(losses: torch.Tensor, mask: torch.Tensor, correct: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per chunk position i: ``bpt_sum_pos{i}``, ``bpt_count_pos{i}``, ``bpt_correct_pos{i}`` (device tensors).

    Why: position 0 is read out at START from frames and instruction only, positions >= 1 (How-ON)
    see the previous step's teacher-forced BPT token, so the overall BPT loss mixes reading the
    boundary with copying the phase forward (issue 11). Sums and counts, not means, so they add
    over micro-batches and ranks in the trainer's one sync all-reduce.
    """
    sums, counts, hits = losses.sum(0), mask.sum(0), (correct.to(mask.dtype) * mask).sum(0)
    out = {}
    for i in range(losses.shape[1]):
        out[f"bpt_sum_pos{i}"], out[f"bpt_count_pos{i}"], out[f"bpt_correct_pos{i}"] = sums[i], counts[i], hits[i]
    return out


def _init_linear(layer: nn.Linear, std: float = 0.02) -> nn.Linear:
    nn.init.normal_(layer.weight, std=std)
    if layer.bias is not None:
        nn.init.zeros_(layer.bias)
    return layer


class CompletionHead(nn.Module, abc.ABC):
    """What the policy needs from a completion head: logits, supervised steps, loss parts, switching score."""

    kind: str

    @abc.abstractmethod
    def target_weights(self, event_offset: torch.Tensor, step_mask: torch.Tensor) -> torch.Tensor:
        """Which steps this head is supervised on (its loss's denominator)."""

    @abc.abstractmethod
    def loss(self, out: torch.Tensor, bpt_ids: torch.Tensor, event_offset: torch.Tensor,
             step_mask: torch.Tensor) -> tuple[Parts, dict[str, torch.Tensor]]:
        """Per-part (sum, count) over the supervised steps, and extras (e.g. correct predictions)."""


class BPTHead(CompletionHead):
    """Categorical posterior p_t(y) over the BPT vocabulary; loss = CE against the event-derived label."""

    kind = "bpt"

    def __init__(self, cfg: BPTCompletionConfig, hidden_size: int, label_smoothing: float = 0.0) -> None:
        super().__init__()
        self.vocab = BPTVocab(cfg.K)
        self.label_smoothing = label_smoothing
        self.proj = _init_linear(nn.Linear(hidden_size, self.vocab.size, bias=False))

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        return self.proj(hidden)

    def target_weights(self, event_offset: torch.Tensor, step_mask: torch.Tensor) -> torch.Tensor:
        return step_mask.float()

    def loss(self, logits: torch.Tensor, bpt_ids: torch.Tensor, event_offset: torch.Tensor,
             step_mask: torch.Tensor) -> tuple[Parts, dict[str, torch.Tensor]]:
        losses, mask = masked_token_losses(logits, bpt_ids, step_mask, self.label_smoothing)
        hit = logits.argmax(-1) == bpt_ids
        correct = (hit & step_mask).sum()
        return ({"bpt": (losses.sum(), mask.sum())},
                {"bpt_correct": correct.float(), **bpt_position_extras(losses.detach(), mask, hit)})

    def score(self, logits: torch.Tensor, kernel: str = "full") -> torch.Tensor:
        return self.vocab.score(logits.float().softmax(-1), kernel)


class _ScalarHead(CompletionHead):
    """One scalar per step from the completion readout; subclasses say which steps and what loss and score."""

    kind = "scalar"

    def __init__(self, cfg: CompletionConfig, hidden_size: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.proj = _init_linear(nn.Linear(hidden_size, 1))

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        return self.proj(hidden).squeeze(-1)

    @property
    def horizon(self) -> int:
        """Regression clip D that scales the targets; 1 for heads that regress nothing (binary, hazard)."""
        return self.cfg.horizon if isinstance(self.cfg, _RegressionCompletionConfig) else 1

    def target_weights(self, event_offset: torch.Tensor, step_mask: torch.Tensor) -> torch.Tensor:
        """Which steps this head is supervised on (its loss's denominator)."""
        return self._weights(baseline_targets(event_offset, self.horizon)) * step_mask.float()

    def loss(self, pred: torch.Tensor, bpt_ids: torch.Tensor, event_offset: torch.Tensor,
             step_mask: torch.Tensor) -> tuple[Parts, dict[str, torch.Tensor]]:
        targets = baseline_targets(event_offset, self.horizon)
        weight = self._weights(targets) * step_mask.float()
        per_step = self._per_step_loss(pred.float(), targets)
        return {"completion": ((per_step * weight).sum(), weight.sum())}, {}

    def _weights(self, t):
        return torch.ones_like(t.done)

    @abc.abstractmethod
    def _per_step_loss(self, pred, t):
        """Per-step loss of the scalar prediction against ``baseline_targets``."""

    @abc.abstractmethod
    def score(self, pred: torch.Tensor) -> torch.Tensor:
        """Per-step switching score s_t."""


class BinaryHead(_ScalarHead):
    """Done logit (done once t >= t*): BCE; score = P(done)."""

    def _per_step_loss(self, pred, t):
        return F.binary_cross_entropy_with_logits(pred, t.done, reduction="none")

    def score(self, pred: torch.Tensor) -> torch.Tensor:
        return pred.float().sigmoid()


class HazardHead(_ScalarHead):
    """Discrete-time hazard: BCE of 'event now' on at-risk steps (t <= t*); score = hazard."""

    def _weights(self, t):
        return t.hazard_at_risk

    def _per_step_loss(self, pred, t):
        return F.binary_cross_entropy_with_logits(pred, t.hazard_event, reduction="none")

    def score(self, pred: torch.Tensor) -> torch.Tensor:
        return pred.float().sigmoid()


class ProgressHead(_ScalarHead):
    """Time-to-event regression (targets / D), pre-event only (STG); score = max(0, R - tte)."""

    def _weights(self, t):
        return t.time_to_event_mask

    def _per_step_loss(self, pred, t):
        return (pred - t.time_to_event) ** 2

    def score(self, pred: torch.Tensor) -> torch.Tensor:
        tte = pred.float().clamp(0.0, 1.0) * self.horizon
        return (self.cfg.score_radius - tte).clamp_min(0.0)


class SignedDistanceHead(_ScalarHead):
    """Signed distance regression clip(t - t*, -D, D) / D; score = max(0, R - |d|)."""

    def _per_step_loss(self, pred, t):
        return (pred - t.signed_distance) ** 2

    def score(self, pred: torch.Tensor) -> torch.Tensor:
        d = pred.float().clamp(-1.0, 1.0) * self.horizon
        return (self.cfg.score_radius - d.abs()).clamp_min(0.0)


#: completion config class -> head class (materialize.py fails loudly on anything else).
COMPLETION_HEADS: dict[type, type[nn.Module]] = {
    BPTCompletionConfig: BPTHead,
    BinaryCompletionConfig: BinaryHead,
    HazardCompletionConfig: HazardHead,
    ProgressCompletionConfig: ProgressHead,
    SignedDistanceCompletionConfig: SignedDistanceHead,
}
