"""``torch.distributed.checkpoint`` ``Stateful`` adapters for the run's small non-tensor state.

Why: the loader position, the scheduler and the step/token counters are registered with the
checkpointer as ``Stateful`` objects (DCP calls ``state_dict`` on save and ``load_state_dict``
after loading), instead of being packed into a json by hand. Their flat int/float values travel as
0-d tensors, so DCP stores them like any replicated tensor and never has to unpickle Python objects
on load (its byte path uses ``torch.load(weights_only=False)``).
"""

from __future__ import annotations

import torch
from torch.distributed.checkpoint.stateful import Stateful


def _to_tensor(key: str, value: object) -> torch.Tensor:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"state entry {key!r}: only int/float values can be checkpointed, got {type(value).__name__}")
    return torch.tensor(value, dtype=torch.int64 if isinstance(value, int) else torch.float64)


def _from_tensor(t: torch.Tensor) -> int | float:
    return int(t.item()) if t.dtype == torch.int64 else float(t.item())


class FlatStateful(Stateful):
    """Wraps an object whose ``state_dict()`` is a flat dict of ints/floats (the loader, the scheduler)."""

    def __init__(self, obj) -> None:
        self.obj = obj

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {k: _to_tensor(k, v) for k, v in self.obj.state_dict().items()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.obj.load_state_dict({k: _from_tensor(v) for k, v in state.items()})


class AttrStateful(Stateful):
    """Checkpoints named int attributes of an owner (the trainer's ``step`` and ``tokens_seen``)."""

    def __init__(self, owner, names: tuple[str, ...]) -> None:
        self.owner, self.names = owner, names

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {n: _to_tensor(n, getattr(self.owner, n)) for n in self.names}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        for n in self.names:
            setattr(self.owner, n, _from_tensor(state[n]))
