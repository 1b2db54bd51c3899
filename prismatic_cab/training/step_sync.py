"""What a training step brings to the host, and when: only on sync steps (log, save and last steps).

Every host read of a device value (``.tolist()``, ``float(norm)``, ``int(tokens)``) makes the CPU wait
until the GPU has drained its queue, so a loop that reads metrics every step can never run ahead of
the device. Between sync steps nothing is read back:

- the loss denominator (global target count) is all-reduced asynchronously and waited for just
  before the first backward (on NCCL a stream wait, not a host wait);
- token counts are host integers taken from the CPU batches, summed over ranks at the next sync;
- the non-finite check is a device-side flag: the first step whose local loss or global gradient
  norm was non-finite.

On a sync step one SUM all-reduce (per-part loss sums, counts, extras, pending tokens) and one MAX
all-reduce (the first non-finite step) end in a single host transfer, before the update. So with
``--log_interval 1`` (the default) every step is checked before its update, as before; with a
larger interval a non-finite step between two sync steps is found at the next one -- still before
that step's update and before any save (save steps are sync steps, and ``nonfinite_state`` checks
what a save writes) -- and the error names the first non-finite step. ``PhaseTimer`` is the
per-phase breakdown ``bench_train.py`` reports (off in training: it synchronises when on).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch
import torch.distributed as dist

from prismatic_cab.training.nonfinite import NonFiniteError


@dataclass
class StepTotals:
    sums: dict[str, float]          # per-part loss sums over the global batch
    counts: dict[str, float]        # per-part target counts
    extras: dict[str, float]
    grad_norm: float
    targets: float                  # the step's global number of targets (the loss denominator)
    tokens: int                     # global real tokens since the previous sync step


def step_totals(step_parts: list, device, grad_norm: torch.Tensor, targets: torch.Tensor, local_tokens: int,
                first_bad_code: torch.Tensor) -> tuple[StepTotals, int]:
    """One SUM and one MAX all-reduce, then one host transfer; ``targets`` and ``grad_norm`` are already global."""
    names = {"sums": sorted(step_parts[0].sums), "counts": sorted(step_parts[0].counts),
             "extras": sorted(step_parts[0].extras)}
    flat = torch.stack([sum(getattr(parts, kind)[n].detach().double() for parts in step_parts)
                        for kind, keys in names.items() for n in keys]
                       + [torch.tensor(float(local_tokens), dtype=torch.float64, device=device)]).to(device)
    dist.all_reduce(flat)
    code = first_bad_code.clone()
    dist.all_reduce(code, op=dist.ReduceOp.MAX)
    values = iter(torch.cat([flat, grad_norm.detach().double().reshape(1).to(device),
                             targets.detach().double().reshape(1).to(device), code.double().reshape(1)]).tolist())
    sums, counts, extras = ({n: next(values) for n in keys} for keys in names.values())
    tokens = int(next(values))
    totals = StepTotals(sums, counts, extras, grad_norm=next(values), targets=next(values), tokens=tokens)
    return totals, int(next(values))


class StepSync:
    """Device-side state between sync steps (first non-finite step), and the interval's host-side timing."""

    def __init__(self, device: torch.device, max_steps: int) -> None:
        self.device, self.max_steps = device, max_steps
        self._code = torch.zeros((), dtype=torch.int64, device=device)  # max_steps + 1 - first bad step, or 0
        self._tokens = 0
        self._since, self._steps, self._wait = time.perf_counter(), 0, 0.0

    def note(self, step: int, step_parts: list, grad_norm: torch.Tensor, local_tokens: int, wait_s: float) -> None:
        """Every step, no host sync: fold this step's finiteness into the device flag, count tokens and wait."""
        local = torch.stack([parts.total_sum().detach().float() for parts in step_parts]).sum()
        bad = ~torch.isfinite(local + grad_norm.detach().float().to(local.device))
        self._code = torch.maximum(self._code, torch.where(bad, self.max_steps + 1 - step, 0).to(self._code))
        self._tokens += local_tokens
        self._steps += 1
        self._wait += wait_s

    def collect(self, step: int, step_parts: list, grad_norm: torch.Tensor, targets: torch.Tensor) -> StepTotals:
        """The sync: global totals of this step; raises if an earlier step since the last sync was non-finite."""
        totals, code = step_totals(step_parts, self.device, grad_norm, targets, self._tokens, self._code)
        self._tokens = 0
        first_bad = self.max_steps + 1 - code if code else None
        if first_bad is not None and first_bad < step:
            raise NonFiniteError(f"step {first_bad}: non-finite loss or gradient norm, found at sync step {step} "
                                 f"(with log_interval > 1 the check runs on log and save steps, so steps "
                                 f"{first_bad}..{step - 1} were applied); stopped before step {step}'s update, no "
                                 f"checkpoint after step {first_bad - 1} was written")
        return totals

    def interval(self) -> tuple[float, int, float]:
        """(seconds, steps, data-wait seconds) since the previous call; resets."""
        now = time.perf_counter()
        out = (now - self._since, self._steps, self._wait)
        self._since, self._steps, self._wait = now, 0, 0.0
        return out


class PhaseTimer:
    """Wall time per phase of the step, summed over steps (for ``bench_train.py``); a no-op unless enabled."""

    def __init__(self, device: torch.device, enabled: bool = False) -> None:
        self.device, self.enabled = device, enabled
        self.totals: dict[str, float] = {}
        self._last = 0.0

    def _now(self) -> float:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        return time.perf_counter()

    def start(self) -> None:
        if self.enabled:
            self._last = self._now()

    def mark(self, phase: str) -> None:
        if self.enabled:
            now = self._now()
            self.totals[phase] = self.totals.get(phase, 0.0) + now - self._last
            self._last = now
