"""Per-step targets of the four completion baselines, all derived from one signed distance d = t - t*.

Keeping a single source (d) means CaB and every baseline see the same event annotation. Steps of
an episode with no success event carry d = ``NO_EVENT``, a large negative number: "the event has
not happened yet and is far away", which every head below interprets correctly without a flag.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: Signed distance used for steps whose episode has no first-success event (far before).
NO_EVENT: int = -(10**6)


@dataclass(frozen=True)
class BaselineTargets:
    """Float targets and 0/1 weights, each of shape (B, C)."""

    done: torch.Tensor          # binary head: 1 once the event has happened (d >= 0)
    hazard_event: torch.Tensor  # hazard head: 1 exactly at the event step (d == 0) ...
    hazard_at_risk: torch.Tensor  # ... supervised only while still at risk (d <= 0)
    time_to_event: torch.Tensor   # progress head: clip(t* - t, 0, D) / D ...
    time_to_event_mask: torch.Tensor  # ... supervised only before/at the event (d <= 0)
    signed_distance: torch.Tensor     # signed-distance head: clip(d, -D, D) / D


def baseline_targets(d: torch.Tensor, horizon: int) -> BaselineTargets:
    """Targets for signed distances ``d`` (int tensor); ``horizon`` is the regression clip D."""
    if horizon <= 0:
        raise ValueError(f"baseline horizon D must be positive, got {horizon}")
    d = d.to(torch.int64)
    before_or_at = (d <= 0).float()
    return BaselineTargets(
        done=(d >= 0).float(),
        hazard_event=(d == 0).float(),
        hazard_at_risk=before_or_at,
        time_to_event=(-d).clamp(0, horizon).float() / horizon,
        time_to_event_mask=before_or_at,
        signed_distance=d.clamp(-horizon, horizon).float() / horizon,
    )
