"""Process group, device and mesh, chosen by the machine and overridable.

Under ``torchrun`` the rank/world come from the environment (multi-node: torchrun's rendezvous);
a plain ``python`` run is one rank on an in-memory store (no network). CUDA -> NCCL, CPU -> gloo.
"""

from __future__ import annotations

import os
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


def init_distributed(device: str = "auto", backend: str = "auto", replicate_degree: int = 1) -> DistContext:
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
