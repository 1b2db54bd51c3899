"""Stack overhead: the full training loop vs a bare forward/backward/optimizer-step loop, same model and batches.

    python vla_scripts/bench_train.py --data_root runs/demo/shards [--size tiny|small] [--steps 20] [--runs 3]

One process, one rank. The full loop is ``FSDPStrategy.train_step`` (loader with workers, global
target counting, gradient-sync control, clipping, schedule, metrics; host syncs only on log steps,
``--log_interval``); the bare loop runs ``loss.backward(); optimizer.step()`` on batches already in
memory. The two loops run ``--runs`` times interleaved (full, bare, full, bare, ...) on the same
model so that machine noise hits both alike; the ratio reported is median(full) / median(bare)
samples/s, with every run's figures. The full loop's time is broken down per phase in ms/step
(loader wait + host-to-device, counting, forward+backward, clipping, metrics/sync, optimizer).
Sizes: ``tiny`` is ``--model_config`` as is; ``small`` is the compute-bound variant (wider, deeper
decoder; ``SIZES`` below). Last line: JSON.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from prismatic_cab.conf.bench import BENCH_TRAIN_SIZES as SIZES
from prismatic_cab.conf.bench import BenchTrainConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.strategy import FSDPStrategy
from prismatic_cab.util.cli import run_cli

HERE = Path(__file__).resolve().parent


def full_run(strategy, steps: int) -> tuple[float, dict[str, float]]:
    """(seconds, per-phase seconds) of ``steps`` full training steps."""
    strategy.timer.totals = {}
    start = time.perf_counter()
    for _ in range(steps):
        strategy.train_step(1)
    return time.perf_counter() - start, dict(strategy.timer.totals)


def bare_run(policy, optimizer, batches) -> float:
    start = time.perf_counter()
    for batch in batches:
        optimizer.zero_grad(set_to_none=True)
        policy.loss(policy(batch), batch).mean().backward()
        optimizer.step()
    return time.perf_counter() - start


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(BenchTrainConfig, argv)
    per_run = args.warmup + args.steps
    with tempfile.TemporaryDirectory() as run_dir:
        cfg = parse_cli(TrainConfig, ["--config_path", args.model_config, *SIZES[args.size], "--data_root",
                                      args.data_root, "--run_dir", run_dir,
                                      "--max_steps", str(10 * per_run * args.runs),
                                      "--global_batch_size", str(args.per_device_batch_size),
                                      "--per_device_batch_size", str(args.per_device_batch_size),
                                      "--log_interval", str(args.log_interval),
                                      "--save_interval", "0", "--data.num_workers", str(args.num_workers),
                                      "--optimizer.lr", "1e-4"])
        ctx = init_distributed(cfg.device, cfg.backend)
        try:
            strategy = FSDPStrategy(cfg, ctx)
            strategy.setup()
            strategy.timer.enabled = True
            policy, optimizer = strategy.policy, strategy.optimizer
            full, bare, phases = [], [], []
            for _ in range(args.runs):
                full_run(strategy, args.warmup)
                seconds, phase = full_run(strategy, args.steps)
                full.append(args.steps * args.per_device_batch_size / seconds)
                phases.append({k: 1e3 * v / args.steps for k, v in phase.items()})
                batches = [strategy.loader.next_microbatch()[2] for _ in range(per_run)]
                bare_run(policy, optimizer, batches[: args.warmup])
                bare.append(args.steps * args.per_device_batch_size / bare_run(policy, optimizer,
                                                                                batches[args.warmup:]))
            strategy.loader.close()
            strategy.release_run_dir()
        finally:
            ctx.teardown()
    full_med, bare_med = statistics.median(full), statistics.median(bare)
    breakdown = {k: round(statistics.median(p[k] for p in phases), 2) for k in phases[0]}
    step_ms = {"full": round(1e3 * args.per_device_batch_size / full_med, 2),
               "bare": round(1e3 * args.per_device_batch_size / bare_med, 2)}
    result = {"size": args.size, "full_loop_samples_per_s": [round(x, 2) for x in full],
              "bare_loop_samples_per_s": [round(x, 2) for x in bare],
              "full_over_bare_median": round(full_med / bare_med, 3), "ms_per_step_median": step_ms,
              "fixed_cost_ms_per_step": round(step_ms["full"] - step_ms["bare"], 2),
              "full_loop_breakdown_ms_per_step_median": breakdown, "steps": args.steps, "runs": args.runs,
              "log_interval": args.log_interval, "per_device_batch_size": args.per_device_batch_size,
              "device": "cuda" if torch.cuda.is_available() else "cpu", "threads": torch.get_num_threads(),
              "num_workers": args.num_workers}
    print(f"{args.size}: full {full_med:.1f} vs bare {bare_med:.1f} samples/s (medians of {args.runs} interleaved "
          f"runs), full/bare = {full_med / bare_med:.3f}; full loop ms/step: {breakdown}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    run_cli(main, sys.argv[1:], finalize=False)  # it starts a process group: see util.cli
