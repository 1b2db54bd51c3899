"""Linear warmup then cosine decay to zero, as a tiny stateful object (exactly resumable)."""

from __future__ import annotations

import math


class WarmupCosine:
    def __init__(self, optimizer, max_lr: float, total_steps: int, warmup_ratio: float = 0.03,
                 min_lr_ratio: float = 0.0) -> None:
        self.optimizer, self.max_lr, self.total_steps = optimizer, max_lr, max(1, total_steps)
        self.warmup_steps = max(1, math.ceil(warmup_ratio * self.total_steps)) if warmup_ratio > 0 else 0
        self.min_lr_ratio = min_lr_ratio
        self.step_count = 0
        self._apply()

    def lr_at(self, step: int) -> float:
        if self.warmup_steps and step < self.warmup_steps:
            return self.max_lr * (step + 1) / self.warmup_steps
        progress = min(1.0, (step - self.warmup_steps) / max(1, self.total_steps - self.warmup_steps))
        cosine = 0.5 * (1.0 + math.cos(math.pi * progress))
        return self.max_lr * (self.min_lr_ratio + (1 - self.min_lr_ratio) * cosine)

    def _apply(self) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr_at(self.step_count)

    @property
    def lr(self) -> float:
        return self.lr_at(self.step_count)

    def step(self) -> None:
        self.step_count += 1
        self._apply()

    def state_dict(self) -> dict:
        return {"step_count": self.step_count, "max_lr": self.max_lr, "total_steps": self.total_steps,
                "warmup_steps": self.warmup_steps}

    def load_state_dict(self, state: dict) -> None:
        self.step_count = int(state["step_count"])
        self._apply()
