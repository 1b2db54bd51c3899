"""Adafactor with the semantics of ``torch.optim.Adafactor``, correct on dim-0 sharded parameters.

Factored second moments for matrices: row statistics (mean over columns) are shard-local; column
statistics (mean over rows), the mean of the row statistics, the parameter RMS and the update RMS
are sums over rows, so they are all-reduced over the shard group. ``torch.optim.Adafactor`` itself
fails on DTensors and transformers' version mixes tensor types; this one works on the local
shard and is checked against ``torch.optim.Adafactor`` on one process.
"""

from __future__ import annotations

import math

import torch

from prismatic_cab.training.optim.base import ShardAwareOptimizer


class Adafactor(ShardAwareOptimizer):
    def __init__(self, params, lr: float = 1e-2, beta2_decay: float = -0.8, eps=(None, 1e-3), d: float = 1.0,
                 weight_decay: float = 0.0) -> None:
        super().__init__(params, dict(lr=lr, beta2_decay=beta2_decay, eps=tuple(eps), d=d, weight_decay=weight_decay))

    def init_state(self, p, group, state) -> None:
        shard = self.shard(p)
        state["step"] = 0
        if len(shard.global_shape) == 2:
            rows, cols = shard.global_shape
            param = shard.local(p)
            state["row_var"] = shard.like_param(param.new_zeros(param.shape[0], 1), (rows, 1))
            state["col_var"] = param.new_zeros(1, cols)  # global statistics: identical on every rank
        else:
            state["variance"] = shard.zeros_like_param()

    def update(self, p, group, state) -> None:
        shard = self.shard(p)
        param, grad = shard.local(p), shard.local(p.grad)
        eps1, eps2 = group["eps"]
        eps1 = torch.finfo(param.dtype).eps if eps1 is None else eps1
        state["step"] += 1
        step = state["step"]
        one_minus_beta2 = step ** group["beta2_decay"]
        rho = min(group["lr"], 1.0 / math.sqrt(step))
        numel = math.prod(shard.global_shape)
        param_rms = math.sqrt(float(shard.sum_sq(param)) / numel)
        alpha = max(eps2, param_rms) * rho
        if group["weight_decay"]:
            param.mul_(1.0 - group["lr"] * group["weight_decay"])
        if len(shard.global_shape) == 2:
            rows, cols = shard.global_shape
            row_var, col_var = shard.local(state["row_var"]), state["col_var"]
            sq = grad.float().square()
            row_var.lerp_(sq.sum(-1, keepdim=True).div_(cols).to(row_var.dtype), one_minus_beta2)
            col_sum = shard.all_reduce_sum(sq.sum(0, keepdim=True))
            col_var.lerp_(col_sum.div_(rows).to(col_var.dtype), one_minus_beta2)
            row_mean = shard.all_reduce_sum(row_var.sum().reshape(1)) / rows
            var_estimate = (row_var @ col_var).div_(row_mean.clamp_(min=eps1))
        else:
            variance = shard.local(state["variance"])
            variance.lerp_(grad * grad, one_minus_beta2)
            var_estimate = variance.clone()
        update = var_estimate.clamp_(min=eps1 * eps1).rsqrt_().mul_(grad)
        update_rms = math.sqrt(float(shard.sum_sq(update)) / numel)
        denom = max(1.0, update_rms / group["d"])
        param.add_(update, alpha=-alpha / denom)
