"""FSDP2 (``fully_shard``) for the policy: vision tower one unit, each decoder block a unit, then the root.

The frozen tower is sharded like the rest (it is large) but never gathers gradients; with
``model.freeze_vision`` false the same unit reduce-scatters its gradients like any other. Mixed
precision: bf16 parameters with fp32 gradient reduction on GPUs, plain fp32 on CPUs. HSDP comes
from a 2-D mesh (replicate x shard). Activation checkpointing uses the HF decoder layers' own
non-reentrant checkpointing; our forward passes ``use_cache=False``, so recomputation never
appends to a KV cache twice. Gradients are *summed* over ranks (gradient divide factor 1): the
training loss is already normalised by the global number of targets, so no rank multiplies its
loss by the world size to undo FSDP's default averaging.
"""

from __future__ import annotations

import torch
from torch.distributed.device_mesh import DeviceMesh
from torch.distributed.fsdp import FSDPModule, MixedPrecisionPolicy, fully_shard

from prismatic_cab.models.policy import CaBPolicy


def mixed_precision(precision: str, device: torch.device) -> tuple[MixedPrecisionPolicy | None, str]:
    """The policy and its name; ``auto`` is bf16 on CUDA and fp32 elsewhere."""
    if precision == "auto":
        precision = "bf16" if device.type == "cuda" else "fp32"
    if precision == "bf16":
        return MixedPrecisionPolicy(param_dtype=torch.bfloat16, reduce_dtype=torch.float32), "bf16"
    return None, "fp32"


def apply_fsdp(policy: CaBPolicy, mesh: DeviceMesh, precision: str = "auto", activation_checkpointing: bool = False,
               reshard_after_forward: bool = True) -> str:
    """Shard ``policy`` in place; returns the precision used."""
    if activation_checkpointing:
        policy.decoder.gradient_checkpointing_enable(gradient_checkpointing_kwargs={"use_reentrant": False})
    mp_policy, name = mixed_precision(precision, torch.device(mesh.device_type))
    kwargs = {"mesh": mesh, "reshard_after_forward": reshard_after_forward}
    if mp_policy is not None:
        kwargs["mp_policy"] = mp_policy
    fully_shard(policy.vision_tower, **kwargs)
    for layer in policy.decoder.layers:
        fully_shard(layer, **kwargs)
    fully_shard(policy, **kwargs)
    for module in policy.modules():
        if isinstance(module, FSDPModule):
            module.set_gradient_divide_factor(1.0)  # sum: the loss carries the global normalisation
            module.set_force_sum_reduction_for_comms(True)  # plain SUM (gloo has no PREMUL_SUM; NCCL zero-copy)
    return name
