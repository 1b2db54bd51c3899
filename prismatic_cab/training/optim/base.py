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
                state = self.state[p]
                if not state:
                    self.init_state(p, group, state)
                self.update(p, group, state)
        return loss

    def init_state(self, p: Tensor, group: dict, state: dict) -> None:  # pragma: no cover - abstract
        """Allocate this parameter's state (also used, on ``meta`` shards, by the memory plan)."""
        raise NotImplementedError

    def update(self, p: Tensor, group: dict, state: dict) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def plan_state_bytes(self, shards: dict[int, ParamShard]) -> int:
        """Bytes of state one rank holds, allocating it for the given (e.g. simulated, meta) shards."""
        self._shards.update(shards)
        total = 0
        for group in self.param_groups:
            for p in group["params"]:
                state: dict = {}
                self.init_state(p, group, state)
                total += sum(v.numel() * v.element_size() for v in _tensors(state))
        return total


def _tensors(state: dict):
    for v in state.values():
        if isinstance(v, Tensor):
            yield v.to_local() if hasattr(v, "to_local") else v


def local(t: Tensor) -> Tensor:
    return t.to_local() if hasattr(t, "to_local") else t


def adam_moments(state: dict, grad: Tensor, beta1: float, beta2: float) -> tuple[Tensor, Tensor]:
    """Update the first/second moments in ``state`` with ``grad``; returns their local views."""
    m, v = local(state["exp_avg"]), local(state["exp_avg_sq"])
    m.mul_(beta1).add_(grad, alpha=1.0 - beta1)
    v.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
    return m, v
