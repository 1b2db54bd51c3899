"""``ShardLoader``: this rank's micro-batches in schedule order, with exact resume and data-wait timing.

State is the number of optimizer steps consumed (plus the schedule's identity), so it can be
restored mid-epoch and onto another world size; worker prefetching never changes what comes next.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import torch

from prismatic_cab.data.sampler import GlobalBatchSchedule, accumulation_steps


class _MicroBatchSampler:
    """Endless index lists for (step, micro) from ``start_step`` on; holds no reference to the loader."""

    def __init__(self, schedule: GlobalBatchSchedule, accumulation: int, rank: int, world_size: int,
                 per_device: int, start_step: int) -> None:
        self.schedule, self.accumulation, self.start_step = schedule, accumulation, start_step
        self.rank, self.world_size, self.per_device = rank, world_size, per_device

    def __iter__(self):
        step = self.start_step
        while True:
            for micro in range(self.accumulation):
                yield self.schedule.rank_batch(step, micro, self.rank, self.world_size, self.per_device).tolist()
            step += 1


class ShardLoader:
    def __init__(self, dataset, collate, global_batch_size: int, per_device_batch_size: int, seed: int,
                 rank: int = 0, world_size: int = 1, num_workers: int = 0, prefetch_factor: int = 2) -> None:
        self.dataset, self.collate = dataset, collate
        self.accumulation = accumulation_steps(global_batch_size, per_device_batch_size, world_size)
        self.schedule = GlobalBatchSchedule(len(dataset), global_batch_size, seed)
        self.rank, self.world_size, self.per_device_batch_size = rank, world_size, per_device_batch_size
        self.num_workers, self.prefetch_factor = num_workers, prefetch_factor
        self.next_step = 0          # first optimizer step not yet fully consumed
        self._consumed_micro = 0
        self._iterator = None
        self.last_wait_s = 0.0      # seconds the last micro-batch was waited for

    def _start(self) -> Iterator:
        kwargs = {"prefetch_factor": self.prefetch_factor, "persistent_workers": False} if self.num_workers else {}
        sampler = _MicroBatchSampler(self.schedule, self.accumulation, self.rank, self.world_size,
                                     self.per_device_batch_size, self.next_step)
        return iter(torch.utils.data.DataLoader(self.dataset, batch_sampler=sampler, collate_fn=self.collate,
                                                num_workers=self.num_workers, **kwargs))

    def next_microbatch(self):
        """(step, micro, batch) of the next micro-batch this rank must process."""
        if self._iterator is None:
            self._iterator = self._start()
        t0 = time.perf_counter()
        batch = next(self._iterator)
        self.last_wait_s = time.perf_counter() - t0
        step, micro = self.next_step, self._consumed_micro
        self._consumed_micro += 1
        if self._consumed_micro == self.accumulation:
            self.next_step, self._consumed_micro = self.next_step + 1, 0
        return step, micro, batch

    def state_dict(self) -> dict:
        if self._consumed_micro:
            raise RuntimeError("loader state can only be saved between optimizer steps")
        return {"next_step": self.next_step, "seed": self.schedule.seed,
                "global_batch_size": self.schedule.global_batch_size, "num_examples": self.schedule.num_examples}

    def load_state_dict(self, state: dict) -> None:
        for key in ("seed", "global_batch_size", "num_examples"):
            mine = {"seed": self.schedule.seed, "global_batch_size": self.schedule.global_batch_size,
                    "num_examples": self.schedule.num_examples}[key]
            if int(state[key]) != mine:
                raise ValueError(f"loader state has {key}={state[key]}, this run has {key}={mine}")
        self.close()
        self.next_step, self._consumed_micro = int(state["next_step"]), 0

    def close(self) -> None:
        """Stop worker processes now (not whenever the garbage collector gets to them)."""
        iterator, self._iterator = self._iterator, None
        shutdown = getattr(iterator, "_shutdown_workers", None)
        if shutdown is not None:
            shutdown()
