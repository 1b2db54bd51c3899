"""Per-step metrics: ``run_dir/metrics.jsonl`` (kept and appended across resumes) and optional wandb.

Throughput is measured honestly: wall time of the whole optimizer step (data wait included),
samples and real (non-padding) tokens of the global batch; MFU only where the accelerator's peak
is known (GPUs), never made up on CPUs.

A run dir on an object store (an fsspec URL, ``location.py``) cannot be appended to: rank 0
appends to a local spool file (under a temporary folder; wandb's offline files go there too)
and uploads the whole file -- one PUT, so readers see either the previous or the new complete
file -- on log steps at most every ``UPLOAD_EVERY_S`` seconds, and always on checkpoint steps
(``flush``) and at the end (``close``). A run killed between uploads loses at most those lines
past its last checkpoint, which a resume drops anyway (lines past the resumed step are dropped,
see ``MetricsLog``). Uploads are host I/O on log steps only: no device sync is added.

With ``--wandb.mode offline|online`` every record also goes to rank 0's wandb run under the same names: one
run per run dir, continued by every resume, each step once (``wandb_run.py``).
"""

from __future__ import annotations

import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

import torch

from prismatic_cab.training.location import Location
from prismatic_cab.training.wandb_run import WandbRun, resolve_run_id, store_run_id
from prismatic_cab.util.io import atomic_write_text

#: on an object store, ``metrics.jsonl`` is re-uploaded at most this often (seconds) between checkpoints
UPLOAD_EVERY_S = 30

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
    """Rank 0 writes; on resume, lines past the resumed step (from a crashed run) are dropped first.

    ``path`` is the local file appended to: ``run_dir/metrics.jsonl`` itself, or the spool of a URL's.
    ``wandb_run_id`` is the run dir's wandb run id (``wandb_run.py``): None on other ranks, and with wandb
    disabled in a run dir that never had one; ``saved_state`` is the resumed checkpoint's train state, whose
    id serves when the run dir lost its own."""

    def __init__(self, run_dir: str | Path | Location, enabled: bool, resume_step: int | None, wandb_cfg=None,
                 config: dict | None = None, saved_state: dict | None = None) -> None:
        self.target = Location(run_dir) / "metrics.jsonl"
        self._spool_dir = None if self.target.local is not None or not enabled else \
            Path(tempfile.mkdtemp(prefix="metrics-spool-"))
        self.path = self.target.local if self._spool_dir is None else self._spool_dir / "metrics.jsonl"
        self.enabled = enabled
        self.wandb_run_id: str | None = None
        self._wandb: WandbRun | None = None
        self._uploaded = 0.0
        if not enabled:
            return
        kept = []
        if resume_step is not None and self.target.exists():
            kept = [line for line in self.target.read_text().splitlines()
                    if line.strip() and json.loads(line)["step"] <= resume_step]
            atomic_write_text(self.path, "".join(line + "\n" for line in kept))
        elif resume_step is None:
            atomic_write_text(self.path, "")
        self.flush()
        if wandb_cfg is not None:
            run_dir = Location(run_dir)
            self.wandb_run_id = resolve_run_id(run_dir, wandb_cfg.mode, resume_step, saved_state)
            if wandb_cfg.mode != "disabled":
                store_run_id(run_dir, self.wandb_run_id)
                self._wandb = WandbRun(wandb_cfg, self.wandb_run_id, self.path.parent, config,
                                       resumed=resume_step is not None, kept=[json.loads(line) for line in kept])

    def log(self, record: dict) -> None:
        if not self.enabled:
            return
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
        if time.monotonic() - self._uploaded >= UPLOAD_EVERY_S:
            self.flush()
        if self._wandb is not None:
            self._wandb.log(record)

    def flush(self) -> None:
        """Upload the spool to a URL run dir (the whole file, one PUT); nothing to do for a local one."""
        if self.enabled and self._spool_dir is not None and self.path.exists():
            self.target.upload(self.path)
            self._uploaded = time.monotonic()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self._wandb is not None:
                self._wandb.finish()
            if self._spool_dir is not None and self._wandb is None:  # wandb's offline files stay in the spool
                shutil.rmtree(self._spool_dir, ignore_errors=True)
                self._spool_dir = None
