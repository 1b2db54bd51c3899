"""Per-step metrics: ``run_dir/metrics.jsonl`` (kept and appended across resumes) and optional wandb.

Throughput is measured honestly: wall time of the whole optimizer step (data wait included),
samples and real (non-padding) tokens of the global batch; MFU only where the accelerator's peak
is known (GPUs), never made up on CPUs.
"""

from __future__ import annotations

import json
import resource
from pathlib import Path

import torch

from prismatic_cab.util.io import atomic_write_text

# dense bf16 peak FLOP/s by device-name fragment
_PEAK_BF16 = {"H200": 989e12, "H100": 989e12, "A100": 312e12, "RTX 6000 Ada": 364e12, "L40S": 362e12, "A6000": 155e12}


def peak_flops(device: torch.device) -> float | None:
    if device.type != "cuda":
        return None
    name = torch.cuda.get_device_name(device)
    return next((v for k, v in _PEAK_BF16.items() if k in name), None)


def peak_memory_bytes(device: torch.device) -> int:
    if device.type == "cuda":
        return int(torch.cuda.max_memory_allocated(device))
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024  # Linux reports KiB


class MetricsLog:
    """Rank 0 writes; on resume, lines past the resumed step (from a crashed run) are dropped first."""

    def __init__(self, run_dir: str | Path, enabled: bool, resume_step: int | None, wandb_cfg=None,
                 config: dict | None = None) -> None:
        self.path = Path(run_dir) / "metrics.jsonl"
        self.enabled = enabled
        self._wandb = None
        if not enabled:
            return
        if resume_step is not None and self.path.exists():
            kept = [line for line in self.path.read_text().splitlines()
                    if line.strip() and json.loads(line)["step"] <= resume_step]
            atomic_write_text(self.path, "".join(line + "\n" for line in kept))
        elif resume_step is None:
            atomic_write_text(self.path, "")
        if wandb_cfg is not None and wandb_cfg.mode != "disabled":
            try:
                import wandb
            except ImportError as err:
                raise ValueError("wandb.mode is not 'disabled' but wandb is not installed: "
                                 "pip install -e '.[wandb]'") from err
            self._wandb = wandb.init(project=wandb_cfg.project, entity=wandb_cfg.entity, mode=wandb_cfg.mode,
                                     dir=str(self.path.parent), config=config, resume="allow")

    def log(self, record: dict) -> None:
        if not self.enabled:
            return
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
        if self._wandb is not None:
            self._wandb.log(record, step=record["step"])

    def close(self) -> None:
        if self._wandb is not None:
            self._wandb.finish()
