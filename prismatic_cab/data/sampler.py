"""The global batch schedule: batch k of the run is a pure function of (seed, k).

Examples are visited in one seeded permutation per epoch; global batch k holds positions
[k*G, (k+1)*G) of the endless concatenation of epochs. Each rank reads only its slice of each
micro-step, so the sequence of *global* batches is the same for any world size, per-device batch
and accumulation, and resuming (also onto another world size) needs only the step number.
"""

from __future__ import annotations

import numpy as np


def accumulation_steps(global_batch_size: int, per_device_batch_size: int, world_size: int) -> int:
    """Gradient accumulation steps, refusing combinations that do not tile the global batch."""
    if global_batch_size < 1 or per_device_batch_size < 1 or world_size < 1:
        raise ValueError(f"batch sizes and world size must be >= 1, got global_batch_size={global_batch_size}, "
                         f"per_device_batch_size={per_device_batch_size}, world_size={world_size}")
    per_micro = per_device_batch_size * world_size
    if global_batch_size % per_micro:
        raise ValueError(f"global_batch_size={global_batch_size} is not a multiple of per_device_batch_size="
                         f"{per_device_batch_size} x world_size={world_size} = {per_micro}")
    return global_batch_size // per_micro


class GlobalBatchSchedule:
    def __init__(self, num_examples: int, global_batch_size: int, seed: int) -> None:
        if num_examples < 1:
            raise ValueError("the dataset has no examples")
        self.num_examples, self.global_batch_size, self.seed = num_examples, global_batch_size, seed
        self._perms: dict[int, np.ndarray] = {}

    def permutation(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            if len(self._perms) > 2:
                self._perms.pop(min(self._perms))
            self._perms[epoch] = np.random.default_rng([self.seed, epoch]).permutation(self.num_examples)
        return self._perms[epoch]

    def global_batch(self, step: int) -> np.ndarray:
        positions = step * self.global_batch_size + np.arange(self.global_batch_size)
        epochs, offsets = np.divmod(positions, self.num_examples)
        return np.array([self.permutation(int(e))[o] for e, o in zip(epochs, offsets)], dtype=np.int64)

    def rank_batch(self, step: int, micro: int, rank: int, world_size: int, per_device: int) -> np.ndarray:
        """This rank's examples for micro-step ``micro`` of optimizer step ``step``."""
        start = micro * world_size * per_device + rank * per_device
        return self.global_batch(step)[start:start + per_device]
