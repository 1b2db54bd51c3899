"""APOLLO and APOLLO-Mini (Zhu et al., 2024): AdamW moments on a random low-rank projection of the
gradient, used only to estimate a per-channel (APOLLO) or per-tensor (APOLLO-Mini) scaling of the
raw gradient; with Fira's norm-growth limiter and decoupled weight decay.

Correct on dim-0 sharded parameters (apollo-torch is not, and running it per shard is a
different algorithm). The projection side is chosen from the *global* shape, with the same seed
on every rank: for a tall m x n matrix (m >= n) the projection mixes columns, R = G P^T (m x r),
which is shard-local; for a wide one it mixes rows, R = P G (r x n), which needs one all-reduce
of r x n floats over the shard group. Either way the moments are sharded, never replicated: a tall
matrix's m x r moments by rows like the parameter, a wide one's r x n moments by columns (each rank
keeps its columns of the all-reduced R; the 1 x n channel factors are gathered with one all-reduce
of n floats). Tensor norms and the limiter's norm are sums over the shard group. The projection is
regenerated from (seed, parameter, block of ``update_proj_gap`` steps), so it is never stored:
optimizer state stays tensors and ints.

References: the projected update follows apollo-torch (``step_size = lr * sqrt(1 - beta2^t) /
(1 - beta1^t)``, eps inside the normalisation, weight decay ``p -= lr * wd * p`` after the step);
the non-projected parameters get this package's one AdamW update (``base.adamw_update``, which
follows ``torch.optim.AdamW``).
"""

from __future__ import annotations

import math
import zlib

import torch

from prismatic_cab.training.optim.base import ShardAwareOptimizer, adam_moments, adamw_update


def projection(seed: int, name: str, block: int, shape: tuple[int, int], rank: int, device, dtype) -> torch.Tensor:
    """Gaussian r-row projection with variance 1/r, identical on every rank."""
    key = zlib.crc32(f"{seed}|{name}|{block}".encode())
    g = torch.Generator(device="cpu").manual_seed(key)
    return (torch.randn(shape, generator=g, dtype=torch.float32) / math.sqrt(rank)).to(device=device, dtype=dtype)


class Apollo(ShardAwareOptimizer):
    """Param groups with ``rank`` set are projected; the others get plain AdamW."""

    def __init__(self, params, lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-6, weight_decay: float = 0.0,
                 scale_type: str = "channel", scale: float = 1.0, update_proj_gap: int = 200, seed: int = 0,
                 limiter_growth: float = 1.01) -> None:
        if scale_type not in ("channel", "tensor"):
            raise ValueError(f"optimizer.scale_type: expected 'channel' or 'tensor', got {scale_type!r}")
        super().__init__(params, dict(lr=lr, betas=tuple(betas), eps=eps, weight_decay=weight_decay, rank=None,
                                      scale_type=scale_type, scale=scale, update_proj_gap=update_proj_gap,
                                      names=None, limiter_growth=limiter_growth))
        self.seed = seed
        self._proj_cache: dict[tuple[int, int], torch.Tensor] = {}

    def _projected(self, shard, group) -> bool:
        return group["rank"] is not None and len(shard.global_shape) == 2

    def init_state(self, p, group, state) -> None:
        shard = self.shard(p)
        state["step"] = 0
        if not self._projected(shard, group):
            state["exp_avg"], state["exp_avg_sq"] = shard.zeros_like_param(), shard.zeros_like_param()
            return
        rows, cols = shard.global_shape
        rank, param = group["rank"], shard.local(p)
        if rows >= cols:  # tall: moments of G P^T, rows sharded like the parameter
            make = lambda: shard.like_param(param.new_zeros(param.shape[0], rank, dtype=torch.float32),  # noqa: E731
                                            (rows, rank))
        else:             # wide: moments of P G, columns sharded over the same ranks
            _, size = shard.column_range(cols)
            make = lambda: shard.like_param_columns(param.new_zeros(rank, size, dtype=torch.float32),  # noqa: E731
                                                    (rank, cols))
        state["exp_avg"], state["exp_avg_sq"] = make(), make()
        state["scaled_grad_norm"] = param.new_zeros((), dtype=torch.float32)  # 0 = no previous step yet

    def update(self, p, group, state) -> None:
        shard = self.shard(p)
        param, grad = shard.local(p), shard.local(p.grad)
        beta1, beta2 = group["betas"]
        state["step"] += 1
        if not self._projected(shard, group):
            adamw_update(param, grad, state, group["lr"], group["betas"], group["eps"], group["weight_decay"])
            return
        step = state["step"]
        bc1, bc2 = 1.0 - beta1**step, 1.0 - beta2**step
        step_size = group["lr"] * math.sqrt(bc2) / bc1
        param.add_(self._scaled_gradient(p, shard, grad, group, state), alpha=-step_size)
        if group["weight_decay"]:
            param.add_(param, alpha=-group["lr"] * group["weight_decay"])

    def _scaled_gradient(self, p, shard, grad, group, state) -> torch.Tensor:
        rows, cols = shard.global_shape
        rank = group["rank"]
        tall = rows >= cols
        name = group["names"][next(i for i, q in enumerate(group["params"]) if q is p)]
        block = (state["step"] - 1) // group["update_proj_gap"]
        cache_key = (id(p), block)
        if cache_key not in self._proj_cache:
            self._proj_cache = {k: v for k, v in self._proj_cache.items() if k[0] != id(p)}
            shape = (rank, cols) if tall else (rows, rank)
            self._proj_cache[cache_key] = projection(self.seed, name, block, shape, rank, grad.device, grad.dtype)
        proj = self._proj_cache[cache_key]
        g = grad.float()
        if tall:  # (m_local x n) @ (n x r): rows stay local
            low = g @ proj.float().t()
        else:     # (r x m_local) @ (m_local x n), summed over the shard group; keep this rank's columns
            local_rows = proj[shard.row_offset:shard.row_offset + g.shape[0]].float()
            offset, size = shard.column_range(cols)
            low = shard.all_reduce_sum(local_rows.t() @ g)[:, offset:offset + size]
        m, v = adam_moments(state, low, *group["betas"])
        normed = m / v.sqrt().add_(group["eps"])
        if group["scale_type"] == "channel":
            if tall:  # per row of G: norms over the r projected columns (local rows)
                factor = normed.norm(dim=1, keepdim=True) / (low.norm(dim=1, keepdim=True) + 1e-8)
            else:     # per column of G: this rank's columns, then all of them
                factor = normed.norm(dim=0, keepdim=True) / (low.norm(dim=0, keepdim=True) + 1e-8)
                factor = shard.gather_columns(factor, cols)
        else:  # rows (tall) or columns (wide) of R are spread over the shard group
            factor = shard.sum_sq(normed).sqrt() / (shard.sum_sq(low).sqrt() + 1e-8)
        scaled = g * factor
        norm = shard.sum_sq(scaled).sqrt()
        if state["step"] > 1:  # Fira's norm-growth limiter
            limiter = torch.clamp(norm / (state["scaled_grad_norm"] + 1e-8), min=group["limiter_growth"])
            limiter = limiter / group["limiter_growth"]
            scaled = scaled / limiter
            norm = norm / limiter
        state["scaled_grad_norm"].copy_(norm)
        return (scaled * math.sqrt(group["scale"])).to(grad.dtype)
