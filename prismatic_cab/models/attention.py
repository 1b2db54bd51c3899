"""The policy's attention mask: a bidirectional prefix and a causal suffix.

Prefix (frames + instruction) attends bidirectionally within itself, as PaliGemma's prefix-LM
does; the suffix attends to the whole prefix and causally to itself, so the completion readout of
step t (at START / MOUSE_{t-1}) can never see BUTTON_t, MOUSE_t or anything later: no
action->phase leakage, by construction. Padding keys are never attended.
"""

from __future__ import annotations

import torch

from prismatic_cab.models.layout import Segment


def prefix_lm_allowed(segments: torch.Tensor) -> torch.Tensor:
    """Boolean (B, L, L), True where query i may attend key j, from (B, L) ``Segment`` ids.

    Prefix = PAD/IMAGE/TEXT positions (they must all precede the suffix); keys that are PAD are
    never attended, and a PAD query sees only itself so no row is empty.
    """
    length, device = segments.shape[1], segments.device
    valid = segments != int(Segment.PAD)
    is_prefix = segments < int(Segment.START)
    causal = torch.ones(length, length, dtype=torch.bool, device=device).tril()
    structure = causal[None] | (is_prefix[:, :, None] & is_prefix[:, None, :])  # prefix block is bidirectional
    allowed = structure & valid[:, None, :]
    eye = torch.eye(length, dtype=torch.bool, device=device)[None]
    return allowed | (eye & ~valid[:, :, None])


def additive_mask(allowed: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """(B, Q, K) boolean -> (B, 1, Q, K) additive mask (0 or the dtype's minimum), as HF's eager/sdpa accept."""
    zero = torch.zeros((), dtype=dtype, device=allowed.device)
    neg = torch.full((), torch.finfo(dtype).min, dtype=dtype, device=allowed.device)
    return torch.where(allowed, zero, neg)[:, None]


def positions_from_valid(valid: torch.Tensor, start: torch.Tensor | int = 0) -> torch.Tensor:
    """1-indexed positions that count only real tokens, so padding never shifts a sample (PaliGemma is 1-indexed)."""
    return torch.cumsum(valid.long(), dim=1) + (start if isinstance(start, int) else start[:, None])
