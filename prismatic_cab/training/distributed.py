"""Process group, device and mesh, chosen by the machine and overridable.

Under ``torchrun`` the rank/world come from the environment (multi-node: torchrun's rendezvous);
a plain ``python`` run is one rank on an in-memory store (no network). CUDA -> NCCL, CPU -> gloo.

``accelerate launch`` works where it is torchrun underneath (``--multi_gpu --num_processes N``, or an accelerate
config with ``distributed_type: MULTI_GPU``; on a CPU-only machine too: the ranks then use the CPU and gloo) and
sets the same rank variables; training is then bit-identical to torchrun's. What the stack does itself is
refused when accelerate was asked to do it too, in one line naming the option (``check_accelerate_env``):
its FSDP plugin (FSDP2 is applied by ``fsdp.py``; a second wrapping would shard the shards), DeepSpeed,
Megatron-LM, its parallelism config, mixed precision (``--precision``) and dynamo. So is a launch that
started a single process for ``--num_processes`` > 1 (``--cpu``, or no ``--multi_gpu`` on a machine without
GPUs: accelerate's simple launcher, which runs multi-CPU jobs only under mpirun), which would otherwise
train on one rank without a word.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch.distributed.device_mesh import DeviceMesh, init_device_mesh


@dataclass
class DistContext:
    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    backend: str
    mesh: DeviceMesh
    owns_group: bool  # we initialised the process group, so we tear it down

    @property
    def is_rank_zero(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        dist.barrier()

    def teardown(self) -> None:
        if self.owns_group and dist.is_initialized():
            dist.destroy_process_group()


def resolve_device(choice: str) -> str:
    if choice == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' was requested but no CUDA device is available")
    return choice


_TRUE = ("1", "true", "yes", "y", "on")

#: accelerate's launch options that would do what the stack does itself: (env var, option, why not)
_ACCELERATE_REFUSED = (
    ("ACCELERATE_USE_FSDP", "--use_fsdp / distributed_type: FSDP",
     "the stack applies FSDP2 itself (training/fsdp.py) and accelerate's FSDP plugin would wrap the model again"),
    ("ACCELERATE_USE_DEEPSPEED", "--use_deepspeed / distributed_type: DEEPSPEED",
     "the stack shards with its own FSDP2 and optimizers; DeepSpeed would replace both"),
    ("ACCELERATE_USE_MEGATRON_LM", "--use_megatron_lm / distributed_type: MEGATRON_LM",
     "the stack shards with its own FSDP2"),
    ("ACCELERATE_USE_PARALLELISM_CONFIG", "--use_parallelism_config",
     "the stack builds its own mesh (--replicate_degree for HSDP)"),
)


def check_accelerate_env(env: Mapping[str, str], device: str) -> str:
    """Refuse accelerate launch options the stack would not honour or would double; returns the device choice
    (``auto`` becomes ``cpu`` under ``accelerate launch --cpu``)."""
    for var, option, why in _ACCELERATE_REFUSED:
        if env.get(var, "").strip().lower() in _TRUE:
            raise ValueError(f"accelerate launch {option} ({var}={env[var]}): {why}; launch without it, e.g. "
                             "accelerate launch --multi_gpu --num_processes N vla_scripts/train.py ...")
    precision = env.get("ACCELERATE_MIXED_PRECISION", "no").strip().lower()
    if precision not in ("", "no"):
        raise ValueError(f"accelerate launch --mixed_precision {precision} (ACCELERATE_MIXED_PRECISION="
                         f"{env['ACCELERATE_MIXED_PRECISION']}): the stack sets its precision itself; launch with "
                         "--mixed_precision no and use --precision bf16|fp32")
    dynamo = env.get("ACCELERATE_DYNAMO_BACKEND", "no").strip().lower()
    if dynamo not in ("", "no"):
        raise ValueError(f"accelerate launch --dynamo_backend {dynamo} (ACCELERATE_DYNAMO_BACKEND="
                         f"{env['ACCELERATE_DYNAMO_BACKEND']}): the stack does not compile its model; launch with "
                         "--dynamo_backend no")
    launched_by_accelerate = "ACCELERATE_MIXED_PRECISION" in env or "ACCELERATE_USE_CPU" in env
    if launched_by_accelerate and "MASTER_ADDR" in env and "WORLD_SIZE" not in env:
        raise ValueError("accelerate launch started this as its only process although --num_processes (or "
                         "--num_machines) is > 1: with --cpu, or without --multi_gpu on a machine without GPUs, "
                         "accelerate runs the script once (multi-CPU only under mpirun); use accelerate launch "
                         "--multi_gpu --num_processes N (the ranks use the CPU and gloo where there is no GPU) "
                         "or torchrun --nproc_per_node N")
    if env.get("ACCELERATE_USE_CPU", "").strip().lower() in _TRUE:
        if device == "cuda":
            raise ValueError("device: 'cuda' was requested but accelerate launch --cpu asks for the CPU")
        return "cpu"
    return device


def init_distributed(device: str = "auto", backend: str = "auto", replicate_degree: int = 1) -> DistContext:
    device = check_accelerate_env(os.environ, device)
    device_type = resolve_device(device)
    backend = ("nccl" if device_type == "cuda" else "gloo") if backend == "auto" else backend
    rank, world = int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))
    local_rank = int(os.environ.get("LOCAL_RANK", 0))
    if device_type == "cuda":
        torch.cuda.set_device(local_rank)
    dev = torch.device(device_type, local_rank) if device_type == "cuda" else torch.device("cpu")
    owns = not dist.is_initialized()
    if owns:
        if "MASTER_ADDR" in os.environ:
            dist.init_process_group(backend, rank=rank, world_size=world,
                                    device_id=dev if device_type == "cuda" else None)
        else:
            if world != 1:
                raise ValueError(f"WORLD_SIZE={world} without MASTER_ADDR: launch multi-rank jobs with torchrun")
            dist.init_process_group(backend, store=dist.HashStore(), rank=0, world_size=1)
    if world % replicate_degree:
        if owns:  # leave no half-initialised process group behind
            dist.destroy_process_group()
        raise ValueError(f"replicate_degree={replicate_degree} must divide the world size {world}")
    if replicate_degree > 1:
        mesh = init_device_mesh(device_type, (replicate_degree, world // replicate_degree),
                                mesh_dim_names=("replicate", "shard"))
    else:
        mesh = init_device_mesh(device_type, (world,), mesh_dim_names=("shard",))
    return DistContext(rank, world, local_rank, dev, backend, mesh, owns)
