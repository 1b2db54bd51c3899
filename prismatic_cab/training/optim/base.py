"""Shared skeleton of our optimizers: per-parameter state of tensors and ints, created lazily.

Lazy creation matters for checkpointing: ``torch.distributed.checkpoint``'s optimizer state-dict
helpers initialise state with one zero-lr step before a load, and a state written in ``__init__``
(as apollo-torch does) would make that initialisation skip, so the loaded moments would silently
be dropped.
"""

from __future__ import annotations

import torch
from torch import Tensor

from prismatic_cab.training.optim.sharding import ParamShard


class ShardAwareOptimizer(torch.optim.Optimizer):
    def __init__(self, params, defaults: dict) -> None:
        super().__init__(params, defaults)
        self._shards: dict[int, ParamShard] = {}

    def shard(self, p: Tensor) -> ParamShard:
        if id(p) not in self._shards:
            self._shards[id(p)] = ParamShard(p)
        return self._shards[id(p)]

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                self.update(p, group, self.state[p])
        return loss

    def update(self, p: Tensor, group: dict, state: dict) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def adam_moments(state: dict, grad: Tensor, beta1: float, beta2: float, make) -> tuple[Tensor, Tensor]:
    """Update (and lazily create with ``make``) the first/second moments of ``grad``; returns local views."""
    if "exp_avg" not in state:
        state["exp_avg"], state["exp_avg_sq"] = make(), make()
    m = state["exp_avg"].to_local() if hasattr(state["exp_avg"], "to_local") else state["exp_avg"]
    v = state["exp_avg_sq"].to_local() if hasattr(state["exp_avg_sq"], "to_local") else state["exp_avg_sq"]
    m.mul_(beta1).add_(grad, alpha=1.0 - beta1)
    v.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
    return m, v
