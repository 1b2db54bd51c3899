"""Stop on a non-finite loss or gradient norm *before* the optimizer update, and never save one.

Why: a NaN/inf step silently poisons every weight it touches and every checkpoint after it. The
check reads values the step already brings to the host (the all-reduced per-part loss sums and
the global gradient norm travel in one transfer, see ``strategy.global_totals``), so it costs no
extra host synchronisation per step; a save additionally checks the weights and optimizer state
it is about to write (one reduction per save, not per step).
"""

from __future__ import annotations

import math

import torch
import torch.distributed as dist


class NonFiniteError(ValueError):
    """A non-finite training quantity; the message names the step and what was non-finite."""


def check_finite_step(step: int, loss_sums: dict[str, float], grad_norm: float) -> None:
    """Raise ``NonFiniteError`` for step ``step`` (1-based, the step about to be applied) if anything is non-finite."""
    bad = {f"loss_{name}": value for name, value in loss_sums.items() if not math.isfinite(value)}
    if bad:
        parts = ", ".join(f"{k}={v}" for k, v in sorted(bad.items()))
        raise NonFiniteError(f"step {step}: non-finite loss ({parts}); stopped before the update, "
                             f"nothing of this step was applied or saved")
    if not math.isfinite(grad_norm):
        raise NonFiniteError(f"step {step}: non-finite gradient norm ({grad_norm}) with finite loss parts; "
                             f"stopped before the update, nothing of this step was applied or saved")


def _local(t: torch.Tensor) -> torch.Tensor:
    return t.to_local() if hasattr(t, "to_local") else t


def nonfinite_state(model, optimizer) -> list[str]:
    """Names of trainable weights / optimizer-state entries holding a NaN or inf on *any* rank (collective)."""
    named = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    names = {id(p): n for n, p in named}
    checks, labels = [], []
    for name, p in named:
        checks.append(torch.isfinite(_local(p.detach())).all())
        labels.append(name)
    for p, state in optimizer.state.items():
        for key, value in state.items():
            if torch.is_tensor(value) and value.is_floating_point():
                checks.append(torch.isfinite(_local(value)).all())
                labels.append(f"optimizer state {key!r} of {names.get(id(p), '?')}")
    if not checks:
        return []
    bad = (~torch.stack(checks)).to(torch.int32)
    if dist.is_initialized():
        dist.all_reduce(bad)
    return [label for label, flag in zip(labels, bad.tolist()) if flag]
