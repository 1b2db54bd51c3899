"""AdamW (decoupled weight decay, bias-corrected), elementwise on local shards: exact under FSDP2.

The update itself is ``base.adamw_update`` (reference: ``torch.optim.AdamW``), shared with
APOLLO's non-projected parameters so the two can never drift apart.
"""

from __future__ import annotations

from prismatic_cab.training.optim.base import ShardAwareOptimizer, adamw_update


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
        state["step"] += 1
        adamw_update(shard.local(p), shard.local(p.grad), state, group["lr"], group["betas"], group["eps"],
                     group["weight_decay"])
