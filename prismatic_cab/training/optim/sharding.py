"""A view of one (possibly FSDP2-sharded) parameter that optimizers can do exact math on.

FSDP2 shards every parameter along dim 0 (``Shard(0)`` on the mesh's shard dimension; HSDP adds
a ``Replicate`` dimension). Elementwise math is correct on the local shard as is; anything that
reduces over dim 0 (column statistics, norms, a projection that mixes rows) must sum over the
shard group. ``ParamShard`` gives the local tensors, the global shape, this shard's row offset,
an all-reduce over exactly the ranks that hold other rows, and a way to create optimizer state
sharded like the parameter (a DTensor, so ``torch.distributed.checkpoint`` can reshard it).
State that has no rows of the parameter (APOLLO's r x n moments of a wide matrix) is sharded by
*columns* over the same ranks instead (``Shard(1)`` where the parameter has ``Shard(0)``), with
torch's chunking, so it is split rather than replicated and still reshards on load.
Never call ``.item()`` on a Partial DTensor: it silently returns the local value.
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch import Tensor
from torch.distributed.tensor import DTensor, Shard
from torch.distributed.tensor._utils import compute_local_shape_and_global_offset


def _contiguous_stride(shape: tuple[int, ...]) -> tuple[int, ...]:
    stride, acc = [], 1
    for size in reversed(shape):
        stride.append(acc)
        acc *= size
    return tuple(reversed(stride))


class ParamShard:
    def __init__(self, param: Tensor) -> None:
        self.param = param
        self.is_dtensor = isinstance(param, DTensor)
        self.global_shape = tuple(param.shape)
        self.groups: list = []
        self.row_offset = 0
        self._simulated_world = 1  # > 1 only for memory plans: this view is rank 0 of that many
        self._local: Tensor | None = None  # the simulated local shard (memory plans), else None
        if self.is_dtensor:
            mesh, placements = param.device_mesh, param.placements
            for dim, placement in enumerate(placements):
                if isinstance(placement, Shard):
                    if placement.dim != 0:
                        raise ValueError(f"only dim-0 sharding is supported, got {placements}")
                    self.groups.append(mesh.get_group(dim))
            self.row_offset = self._row_offset()

    def _row_offset(self) -> int:
        _, offset = compute_local_shape_and_global_offset(self.global_shape, self.param.device_mesh,
                                                          self.param.placements)
        return int(offset[0]) if offset else 0

    @classmethod
    def simulated(cls, param: Tensor, world_size: int) -> ParamShard:
        """Rank 0's shard of ``param`` under ``world_size``-way dim-0 sharding, as a ``meta`` tensor (memory plans)."""
        shard = cls(param)
        shard._simulated_world = world_size
        rows = -(-param.shape[0] // world_size) if param.dim() else 1
        shard._local = torch.empty((min(rows, param.shape[0]), *param.shape[1:]) if param.dim() else (),
                                   dtype=param.dtype, device="meta")
        return shard

    @property
    def sharded(self) -> bool:
        return bool(self.groups)

    def local(self, t: Tensor) -> Tensor:
        if t is self.param and self._local is not None:
            return self._local
        return t.to_local() if isinstance(t, DTensor) else t

    def zeros_like_param(self) -> Tensor:
        """Optimizer state shaped and sharded exactly like the parameter."""
        return self.like_param(torch.zeros_like(self.local(self.param)), self.global_shape)

    def all_reduce_sum(self, t: Tensor) -> Tensor:
        """In-place sum over the ranks that hold the other rows (no-op when unsharded)."""
        for group in self.groups:
            dist.all_reduce(t, op=dist.ReduceOp.SUM, group=group)
        return t

    def sum_sq(self, local: Tensor) -> Tensor:
        """Global sum of squares of a tensor sharded like the parameter's rows."""
        return self.all_reduce_sum(local.float().square().sum().reshape(1))[0]

    def like_param(self, local: Tensor, global_shape: tuple[int, ...]) -> Tensor:
        """Optimizer state whose rows are sharded like the parameter's (DTensor when sharded)."""
        if not self.is_dtensor:
            return local
        return DTensor.from_local(local, device_mesh=self.param.device_mesh, placements=self.param.placements,
                                  run_check=False, shape=torch.Size(global_shape),
                                  stride=_contiguous_stride(global_shape))

    def _column_placements(self) -> tuple:
        return tuple(Shard(1) if isinstance(pl, Shard) else pl for pl in self.param.placements)

    def column_range(self, cols: int) -> tuple[int, int]:
        """(offset, size) of this rank's columns of an r x ``cols`` state sharded by columns."""
        if self.is_dtensor:
            shape, offset = compute_local_shape_and_global_offset((1, cols), self.param.device_mesh,
                                                                  self._column_placements())
            return int(offset[1]), int(shape[1])
        return 0, min(-(-cols // self._simulated_world), cols)

    def like_param_columns(self, local: Tensor, global_shape: tuple[int, int]) -> Tensor:
        """Optimizer state sharded by columns over the parameter's shard ranks (DTensor when sharded)."""
        if not self.is_dtensor:
            return local
        return DTensor.from_local(local, device_mesh=self.param.device_mesh, placements=self._column_placements(),
                                  run_check=False, shape=torch.Size(global_shape),
                                  stride=_contiguous_stride(global_shape))

    def gather_columns(self, local: Tensor, cols: int) -> Tensor:
        """The full ``... x cols`` tensor from every rank's column slice (one all-reduce of that size)."""
        if not self.sharded:
            return local
        offset, size = self.column_range(cols)
        full = local.new_zeros(*local.shape[:-1], cols)
        full[..., offset:offset + size] = local
        return self.all_reduce_sum(full)
