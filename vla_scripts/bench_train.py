"""Stack overhead: the full training loop vs a bare forward/backward/optimizer-step loop, same model and batches.

    python vla_scripts/bench_train.py --data_root runs/demo/shards [--steps 20] [--per_device_batch_size 4]

One process, one rank. The full loop is ``FSDPStrategy.train_step`` (loader with workers, global
target counting, gradient-sync control, clipping, schedule, metrics); the bare loop runs
``loss.backward(); optimizer.step()`` on batches already in memory. Prints samples/s of both and
their ratio (last line JSON).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.strategy import FSDPStrategy
from prismatic_cab.util.cli import run_cli

HERE = Path(__file__).resolve().parent


@dataclass
class BenchTrainConfig:
    data_root: str = "runs/demo/shards"  # a build_shards output
    steps: int = 20                      # timed steps of each loop
    warmup: int = 3
    per_device_batch_size: int = 4
    model_config: str = str(HERE.parent / "configs" / "cab_tiny.yaml")


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(BenchTrainConfig, argv)
    total = args.steps + args.warmup
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = parse_cli(TrainConfig, ["--config_path", args.model_config, "--data_root", args.data_root,
                                      "--run_dir", run_dir, "--max_steps", str(2 * total),
                                      "--global_batch_size", str(args.per_device_batch_size),
                                      "--per_device_batch_size", str(args.per_device_batch_size),
                                      "--save_interval", "0", "--data.num_workers", "1", "--optimizer.lr", "1e-4"])
        ctx = init_distributed(cfg.device, cfg.backend)
        try:
            strategy = FSDPStrategy(cfg, ctx)
            strategy.setup()
            for _ in range(args.warmup):
                strategy.train_step(1)
            start = time.perf_counter()
            for _ in range(args.steps):
                strategy.train_step(1)
            full = args.steps * args.per_device_batch_size / (time.perf_counter() - start)
            policy, optimizer = strategy.policy, strategy.optimizer
            batches = [strategy.loader.next_microbatch()[2] for _ in range(args.steps)]
            for batch in batches[: args.warmup]:
                optimizer.zero_grad(set_to_none=True)
                policy.loss(policy(batch), batch).mean().backward()
                optimizer.step()
            start = time.perf_counter()
            for batch in batches:
                optimizer.zero_grad(set_to_none=True)
                policy.loss(policy(batch), batch).mean().backward()
                optimizer.step()
            bare = args.steps * args.per_device_batch_size / (time.perf_counter() - start)
            strategy.loader.close()
        finally:
            ctx.teardown()
    result = {"full_loop_samples_per_s": round(full, 2), "bare_loop_samples_per_s": round(bare, 2),
              "overhead_ratio": round(bare / full, 3), "steps": args.steps, "per_device_batch_size":
              args.per_device_batch_size, "device": "cuda" if torch.cuda.is_available() else "cpu",
              "threads": torch.get_num_threads()}
    print(f"full loop {full:.1f} samples/s, bare loop {bare:.1f} samples/s, bare/full = {bare / full:.3f}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
