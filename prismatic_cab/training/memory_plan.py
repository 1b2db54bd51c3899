"""Per-rank memory plan of a training config, computed on the ``meta`` device (no allocation, no network).

Parameters and gradients: FSDP2 dim-0 shards (fp32 master weights; frozen weights sharded too).
Optimizer state: what *our* optimizer implementations allocate -- their ``init_state`` is run on
simulated meta shards of rank 0 (the largest), so replicated pieces (Adafactor's column
statistics) count in full on every rank, and sharded ones (APOLLO's row- or column-sharded
moments) count as rank 0's share. Activations: an estimate (documented below), not a measurement.
"""

from __future__ import annotations

from prismatic_cab.conf.training import OptimizerConfig
from prismatic_cab.models.accounting import sequence_counts
from prismatic_cab.training.optim.materialize import get_optimizer
from prismatic_cab.training.optim.sharding import ParamShard


def _local_numel(p, world_size: int) -> int:
    if p.dim() == 0:
        return 1
    rows = -(-p.shape[0] // world_size)
    return min(rows, p.shape[0]) * (p.numel() // max(p.shape[0], 1))


def activation_bytes(policy, per_device_batch: int, bytes_per_value: int, checkpointing: bool) -> int:
    """Decoder activations kept for backward, per rank (estimate).

    Per layer and token, without checkpointing: the block input, the normalised input, Q, K, V
    and the attention output (~4h + 2 kv*hd), the MLP's gate, up, activation and product (4I) and
    the residual/norm inputs (2h); attention probabilities are not kept (SDPA recomputes them).
    With checkpointing only each block's input (h) is kept, plus one block's full set while it is
    recomputed. The frozen vision tower runs without autograd and keeps nothing; a trained one
    (``model.freeze_vision`` false) keeps the same per-layer set (8h + 4I, no GQA) for every
    image token of every frame, with no checkpointing (only the decoder is checkpointed).
    """
    text = policy.vlm.config.text_config
    h, inter, layers = text.hidden_size, text.intermediate_size, text.num_hidden_layers
    kv = text.num_key_value_heads * text.head_dim
    counts = sequence_counts(policy)
    tokens = per_device_batch * counts["total_tokens_max"]
    per_layer = 6 * h + 2 * kv + 4 * inter
    if checkpointing:
        values = tokens * (layers * h + per_layer)
    else:
        values = tokens * layers * per_layer
    if not policy.cfg.freeze_vision:
        vision = policy.vlm.config.vision_config
        vision_tokens = per_device_batch * counts["image_tokens"]
        values += vision_tokens * vision.num_hidden_layers * (8 * vision.hidden_size + 4 * vision.intermediate_size)
    return int(values * bytes_per_value)


def memory_plan(policy, optimizer_cfg: OptimizerConfig, world_size: int, per_device_batch: int = 1,
                precision: str = "bf16", activation_checkpointing: bool = False) -> dict:
    params = list(policy.parameters())
    unique = list({id(p): p for p in params}.values())
    param_bytes = sum(_local_numel(p, world_size) * 4 for p in unique)
    grad_bytes = sum(_local_numel(p, world_size) * 4 for p in unique if p.requires_grad)
    optimizer = get_optimizer(optimizer_cfg, policy)
    shards = {id(p): ParamShard.simulated(p, world_size) for g in optimizer.param_groups for p in g["params"]}
    optimizer_bytes = optimizer.plan_state_bytes(shards)
    all_params = [p for g in optimizer.param_groups for p in g["params"]]
    full = optimizer.plan_state_bytes({id(p): ParamShard.simulated(p, 1) for p in all_params})
    act = activation_bytes(policy, per_device_batch, 2 if precision in ("bf16", "auto") else 4,
                           activation_checkpointing)
    return {
        "optimizer": optimizer_cfg.optimizer_id,
        "world_size": world_size,
        "optimizer_state_total": full,
        "per_rank": {"params": param_bytes, "grads": grad_bytes, "optimizer_state": optimizer_bytes,
                     "activations": act, "total": param_bytes + grad_bytes + optimizer_bytes + act},
        "assumptions": {"per_device_batch_size": per_device_batch, "activation_dtype_bytes": 2 if precision != "fp32"
                        else 4, "activation_checkpointing": activation_checkpointing,
                        "master_weights": "fp32, FSDP2 dim-0 shards"},
    }
