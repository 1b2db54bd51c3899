"""Does ``torch.compile`` pay for a training step here? Eager against compiled, same model, batches and seed.

    python vla_scripts/bench_compile.py [--modes '[eager, blocks, policy]'] [--steps 20] [--runs 2] [--threads 1]

Modes (``conf.bench.COMPILE_MODES``): ``eager``; ``blocks`` -- each FSDP unit (the vision tower, every decoder
layer) compiled in place before ``fully_shard``, torchtitan's per-block recipe; ``policy`` -- the policy's whole
forward compiled (embeddings, heads and everything between the blocks too). Every (run, mode) is a fresh process, so
each compiled mode pays its compilation in its first step and no process reuses another's caches; runs interleave
the modes (eager, blocks, policy, eager, ...) so that machine noise hits all alike. Each process compiles into its own
empty inductor cache (``TORCHINDUCTOR_CACHE_DIR``, a temporary folder): a warm on-disk cache from an earlier run would
hide the compilation a first training pays. One step is what the trainer does
on one rank: forward, loss, backward, the stack's optimizer step (FSDP2 on a one-rank mesh).

Printed: per mode the first step's seconds (compilation included), the median step time of the timed steps, its
ratio to eager's (the speedup; > 1 = faster), the compile overhead and the steps after which it is paid back, and the
first steps' losses (a compiled step must compute what the eager one does). Last line: JSON. Figures, not
assertions: the trainer does not compile; this says whether it should, for a given model and box.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from multiprocessing import get_context

import torch

from prismatic_cab.conf.bench import BenchCompileConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import get_policy, get_text_tokenizer
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.fsdp import apply_fsdp
from prismatic_cab.training.optim.materialize import get_optimizer
from prismatic_cab.util.cli import run_cli


def compile_in_place(policy, mode: str) -> None:
    """``nn.Module.compile`` keeps the modules and their parameter names (no ``_orig_mod``): checkpoints unchanged."""
    if mode == "blocks":
        policy.vision_tower.compile()
        for layer in policy.decoder.layers:
            layer.compile()
    elif mode == "policy":
        policy.compile()


def measure(mode: str, args: dict) -> dict:
    """One fresh process: (first step seconds, timed step seconds, first losses) of ``mode``."""
    args = BenchCompileConfig(**args)
    torch.set_num_threads(args.threads)
    cfg = parse_cli(TrainConfig, ["--config_path", args.model_config, *args.overrides])
    cache = tempfile.TemporaryDirectory(prefix="inductor-")
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = cache.name   # this process only (a fresh spawn per measurement)
    ctx = init_distributed(cfg.device, cfg.backend)
    try:
        torch.manual_seed(cfg.seed)
        policy = get_policy(cfg.model, device=ctx.device)
        compile_in_place(policy, mode)
        apply_fsdp(policy, ctx.mesh, cfg.precision)
        optimizer = get_optimizer(cfg.optimizer, policy)
        tokenizer = get_text_tokenizer(cfg.model)
        batches = [synthetic_batch(cfg.model, tokenizer, args.batch_size, seed=cfg.seed + i).to(ctx.device)
                   for i in range(4)]
        seconds, losses = [], []
        for i in range(1 + args.warmup + args.steps):
            start = time.perf_counter()
            optimizer.zero_grad(set_to_none=True)
            batch = batches[i % len(batches)]
            loss = policy.loss(policy(batch), batch).mean()
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))  # the host sync that ends the step's timing
            seconds.append(time.perf_counter() - start)
    finally:
        ctx.teardown()
        cache.cleanup()
    return {"first_step_s": seconds[0], "step_s": statistics.median(seconds[1 + args.warmup:]),
            "losses": losses[:3]}


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(BenchCompileConfig, argv)
    runs = {mode: [] for mode in args.modes}
    for _ in range(args.runs):
        for mode in args.modes:
            with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
                runs[mode].append(pool.submit(measure, mode, asdict(args)).result())
    eager = statistics.median(r["step_s"] for r in runs["eager"])
    eager_first = statistics.median(r["first_step_s"] for r in runs["eager"])
    result = {"model_config": args.model_config, "overrides": args.overrides, "batch_size": args.batch_size,
              "threads": args.threads, "steps": args.steps, "runs": args.runs, "modes": {}}
    for mode, rs in runs.items():
        step = statistics.median(r["step_s"] for r in rs)
        overhead = statistics.median(r["first_step_s"] for r in rs) - eager_first
        saved = eager - step
        result["modes"][mode] = {
            "step_s": round(step, 4), "speedup_vs_eager": round(eager / step, 3),
            "first_step_s": [round(r["first_step_s"], 2) for r in rs], "compile_overhead_s": round(overhead, 1),
            "break_even_steps": (round(overhead / saved) if mode != "eager" and saved > 0 else None),
            "step_s_per_run": [round(r["step_s"], 4) for r in rs], "first_losses": rs[0]["losses"]}
        print(f"{mode}: {step * 1e3:.1f} ms/step, {eager / step:.3f}x eager, compile overhead {overhead:.1f} s, "
              f"first losses {[round(x, 5) for x in rs[0]['losses']]}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    run_cli(main, sys.argv[1:], finalize=False)  # its measuring processes start process groups: see util.cli
