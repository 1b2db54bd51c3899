"""AdamW (decoupled weight decay, bias-corrected), elementwise on local shards: exact under FSDP2."""

from __future__ import annotations

import math

from prismatic_cab.training.optim.base import ShardAwareOptimizer, adam_moments


class AdamW(ShardAwareOptimizer):
    def __init__(self, params, lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-8,
                 weight_decay: float = 0.0) -> None:
        super().__init__(params, dict(lr=lr, betas=tuple(betas), eps=eps, weight_decay=weight_decay))

    def init_state(self, p, group, state) -> None:
        state["step"] = 0
        shard = self.shard(p)
        state["exp_avg"], state["exp_avg_sq"] = shard.zeros_like_param(), shard.zeros_like_param()

    def update(self, p, group, state) -> None:
        shard = self.shard(p)
        param, grad = shard.local(p), shard.local(p.grad)
        beta1, beta2 = group["betas"]
        state["step"] += 1
        m, v = adam_moments(state, grad, beta1, beta2)
        bc1, bc2 = 1.0 - beta1 ** state["step"], 1.0 - beta2 ** state["step"]
        if group["weight_decay"]:
            param.mul_(1.0 - group["lr"] * group["weight_decay"])
        denom = (v.sqrt() / math.sqrt(bc2)).add_(group["eps"])
        param.addcdiv_(m, denom, value=-group["lr"] / bc1)
