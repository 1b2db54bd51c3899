"""Shared skeleton of our optimizers: per-parameter state of tensors and ints, created lazily.

Lazy creation matters for checkpointing: ``torch.distributed.checkpoint``'s optimizer state-dict
helpers initialise state with one zero-lr step before a load, and a state written in ``__init__``
(as apollo-torch does) would make that initialisation skip, so the loaded moments would silently
be dropped.
"""

from __future__ import annotations

import math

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


def adamw_update(param: Tensor, grad: Tensor, state: dict, lr: float, betas: tuple[float, float], eps: float,
                 weight_decay: float) -> None:
    """The one AdamW step of this package, on local (shard) tensors; ``state["step"]`` is already incremented.

    Reference: ``torch.optim.AdamW`` (single-tensor, non-amsgrad path), i.e. Loshchilov & Hutter's
    decoupled weight decay as torch places it: ``p *= 1 - lr * wd`` *before* the Adam step, and eps
    added to the bias-corrected ``sqrt(v) / sqrt(1 - beta2^t)``. Used by ``AdamW`` and by APOLLO's
    non-projected parameters (tested against ``torch.optim.AdamW`` for both).
    """
    beta1, beta2 = betas
    step = state["step"]
    m, v = adam_moments(state, grad, beta1, beta2)
    bc1, bc2 = 1.0 - beta1**step, 1.0 - beta2**step
    if weight_decay:
        param.mul_(1.0 - lr * weight_decay)
    denom = (v.sqrt() / math.sqrt(bc2)).add_(eps)
    param.addcdiv_(m, denom, value=-lr / bc1)
