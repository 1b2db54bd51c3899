"""The GPU check: one command that says, in JSON, whether this stack is right and fast on the visible GPUs.

    python vla_scripts/gpu_check.py --out docs/results/gpu_check_h100.json

The CPU lab machines cannot run NCCL, bf16 kernels or the 3B model, so the parts of the stack that
only run there were never exercised; this script runs them in a few minutes and records what it
measured:

1. ``nccl``: one process per visible GPU, NCCL init, an all-reduce checked for its value and timed.
2. ``precision``: bf16 mixed precision (bf16 params, fp32 reduce) vs fp32 on the tiny and the small
   config, the same seeded init and synthetic batches, ``--precision_steps`` optimizer steps; the
   largest relative loss difference against ``--precision_rtol``.
3. ``memory_3b``: the 3B config with random weights (``load_weights false``) on one GPU for each of
   ``--memory_optimizers`` x activation checkpointing off/on x ``--memory_batches``: measured peak
   ``torch.cuda.max_memory_allocated`` vs ``inspect_model.py``'s plan (within ``--plan_tolerance``),
   tokens/s and MFU from a FLOP count that includes the frozen SigLIP tower's forward and attention.

Without CUDA every GPU part is reported as ``skipped`` with the reason and the script exits 0, so it
is tested on CPU (``tests/test_gpu_check.py``, which also runs each check's code on CPU with the tiny
model). The last line printed is the JSON report; ``--out`` also writes it to a file.
"""

from __future__ import annotations

import gc
import json
import math
import os
import socket
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch
import torch.distributed as dist

from prismatic_cab.conf.bench import GpuCheckConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import get_policy, get_text_tokenizer
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.fsdp import apply_fsdp
from prismatic_cab.training.memory_plan import memory_plan
from prismatic_cab.training.metrics import peak_flops
from prismatic_cab.training.optim.materialize import get_optimizer
from prismatic_cab.util.cli import run_cli
from prismatic_cab.util.io import atomic_write_json

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_train import SIZES as BENCH_SIZES  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# the tiny config and bench_train.py's compute-bound "small" variant of it (wider, deeper decoder)
SIZES = {name: (str(ROOT / "configs" / "cab_tiny.yaml"), overrides) for name, overrides in BENCH_SIZES.items()}


# --- a training step on synthetic batches ----------------------------------------------------------
def train_config(config_path: str, overrides: Sequence[str] = ()) -> TrainConfig:
    return parse_cli(TrainConfig, ["--config_path", config_path, *overrides])


def sequence_length(policy, batch) -> int:
    """Tokens the decoder actually runs on per sample (padded text included)."""
    vision = policy.vlm.config.vision_config
    per_frame = (vision.image_size // vision.patch_size) ** 2
    return per_frame * batch.frames.shape[1] + batch.text_ids.shape[1] + policy.layout(batch.chunk_len).length


def training_flops_per_sample(policy, batch) -> float:
    """Model FLOPs of one training sample (no recomputation counted, as MFU is defined).

    Decoder: 6 N per token for its weights plus 12 L T d for attention scores and values (the
    prefix-LM mask runs as dense T x T attention). Projector: forward and weight gradient only (4 N
    per image token; nothing below it needs gradients). Frozen SigLIP: forward only, 2 N per patch
    plus 4 L P d attention per patch per frame -- the term torchtitan's 6N + 12LTd leaves out.
    Heads: 6 N per readout position (3 per step).
    """
    text, vision = policy.vlm.config.text_config, policy.vlm.config.vision_config
    count = lambda module: sum(p.numel() for p in module.parameters())  # noqa: E731
    tokens = sequence_length(policy, batch)
    patches = (vision.image_size // vision.patch_size) ** 2
    frames = batch.frames.shape[1]
    decoder = 6 * count(policy.decoder.layers) * tokens
    decoder += 12 * text.num_hidden_layers * tokens * tokens * text.num_attention_heads * text.head_dim
    projector = 4 * count(policy.projector) * patches * frames
    siglip = frames * (2 * count(policy.vision_tower) * patches
                       + 4 * vision.num_hidden_layers * patches * patches * vision.hidden_size)
    heads = 6 * (count(policy.button_head) + count(policy.mouse_head) + count(policy.completion_head)) * batch.chunk_len
    return float(decoder + projector + siglip + heads)


def run_steps(cfg: TrainConfig, mesh, device: torch.device, precision: str, steps: int, batch_size: int,
              activation_checkpointing: bool = False, warmup: int = 0) -> dict:
    """``warmup + steps`` optimizer steps of our loss/optimizer on FSDP2 (1-rank mesh) with synthetic batches."""
    torch.manual_seed(cfg.seed)
    policy = get_policy(cfg.model, device=device)
    used = apply_fsdp(policy, mesh, precision, activation_checkpointing)
    optimizer = get_optimizer(cfg.optimizer, policy)
    params = [p for p in policy.parameters() if p.requires_grad]
    tokenizer = get_text_tokenizer(cfg.model)
    batches = [synthetic_batch(cfg.model, tokenizer, batch_size, seed=cfg.seed + i).to(device) for i in range(2)]
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
    losses, times = [], []
    for i in range(warmup + steps):
        batch = batches[i % len(batches)]
        start = time.perf_counter()
        parts = policy.loss(policy(batch), batch)
        loss = parts.total_sum() / policy.target_count(batch).clamp(min=1)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, cfg.optimizer.max_grad_norm, foreach=False)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        losses.append(float(loss.detach()))  # host sync: the timing must include the whole step
        times.append(time.perf_counter() - start)
    result = {"precision": used, "losses": losses, "step_s": times[warmup:],
              "flops_per_sample": training_flops_per_sample(policy, batches[0]),
              "tokens_per_sample": sequence_length(policy, batches[0]),
              "peak_memory_bytes": int(torch.cuda.max_memory_allocated(device)) if device.type == "cuda" else None}
    del policy, optimizer, params, batches
    gc.collect()
    if device.type == "cuda":
        torch.cuda.empty_cache()
    return result


# --- the checks --------------------------------------------------------------------------------------
def _nccl_worker(rank: int, world: int, store_path: str, backend: str, numel: int, out_dir: str) -> None:
    device = torch.device("cuda", rank) if backend == "nccl" else torch.device("cpu")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group(backend, store=dist.FileStore(store_path, world), rank=rank, world_size=world,
                            device_id=device if device.type == "cuda" else None)
    try:
        x = torch.full((numel,), float(rank + 1), device=device)
        dist.all_reduce(x)
        ok = bool((x == world * (world + 1) / 2).all())
        dist.barrier()
        start = time.perf_counter()
        for _ in range(5):
            dist.all_reduce(x)
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        seconds = (time.perf_counter() - start) / 5
        busbw = 2 * (world - 1) / world * numel * 4 / seconds / 1e9 if world > 1 else None
        Path(out_dir, f"rank{rank}.json").write_text(json.dumps({"ok": ok, "all_reduce_s": seconds,
                                                                  "bus_bandwidth_gb_s": busbw}))
    finally:
        dist.destroy_process_group()


def check_collectives(world: int, backend: str, megabytes: int) -> dict:
    """All-reduce over ``world`` processes (one per GPU with NCCL; gloo processes in the CPU test)."""
    import torch.multiprocessing as mp

    numel = megabytes * 2**20 // 4
    with tempfile.TemporaryDirectory() as tmp:
        mp.start_processes(_nccl_worker, args=(world, os.path.join(tmp, "store"), backend, numel, tmp), nprocs=world,
                           start_method="spawn")
        ranks = [json.loads(Path(tmp, f"rank{r}.json").read_text()) for r in range(world)]
    ok = all(r["ok"] for r in ranks)
    return {"status": "ok" if ok else "fail", "backend": backend, "world_size": world, "megabytes": megabytes,
            "all_reduce_s": max(r["all_reduce_s"] for r in ranks), "bus_bandwidth_gb_s": ranks[0]["bus_bandwidth_gb_s"],
            **({} if ok else {"reason": "an all-reduce returned a wrong sum"})}


def check_precision(size: str, mesh, device: torch.device, steps: int, batch_size: int, rtol: float) -> dict:
    config_path, overrides = SIZES[size]
    cfg = train_config(config_path, overrides)
    low = run_steps(cfg, mesh, device, "bf16", steps, batch_size)
    ref = run_steps(cfg, mesh, device, "fp32", steps, batch_size)
    rel = max(abs(a - b) / max(abs(b), 1e-12) for a, b in zip(low["losses"], ref["losses"]))
    finite = all(math.isfinite(x) for x in low["losses"] + ref["losses"])
    return {"status": "ok" if finite and rel <= rtol else "fail", "size": size, "steps": steps,
            "max_rel_loss_diff": rel, "rtol": rtol, "loss_bf16": low["losses"], "loss_fp32": ref["losses"],
            "bf16_precision_used": low["precision"]}


def check_memory_case(cfg: TrainConfig, meta_policy, mesh, device: torch.device, batch_size: int,
                      checkpointing: bool, steps: int, tolerance: float) -> dict:
    """Peak memory vs plan, tokens/s and MFU of one (optimizer, checkpointing, batch) case."""
    plan = memory_plan(meta_policy, cfg.optimizer, 1, batch_size, "bf16", checkpointing)
    run = run_steps(cfg, mesh, device, "bf16" if device.type == "cuda" else "fp32", steps, batch_size,
                    checkpointing, warmup=1)
    step_s = sorted(run["step_s"])[len(run["step_s"]) // 2]
    planned, measured = plan["per_rank"]["total"], run["peak_memory_bytes"]
    peak = peak_flops(device)
    case = {"optimizer": cfg.optimizer.optimizer_id, "per_device_batch_size": batch_size,
            "activation_checkpointing": checkpointing, "median_step_s": step_s,
            "tokens_per_s": run["tokens_per_sample"] * batch_size / step_s,
            "mfu": run["flops_per_sample"] * batch_size / step_s / peak if peak else None,
            "peak_memory_bytes": measured, "plan_bytes": planned, "plan": plan["per_rank"],
            "losses": run["losses"]}
    if measured is None:
        case.update(status="skipped", reason=f"no peak-memory counter on {device.type}")
    else:
        case["plan_error"] = abs(measured - planned) / measured
        case["status"] = "ok" if case["plan_error"] <= tolerance else "fail"
        if case["status"] == "fail":
            case["reason"] = f"plan off by {case['plan_error']:.1%} (tolerance {tolerance:.0%}): fix the plan"
    return case


def gpu_report(args: GpuCheckConfig, device: torch.device, mesh) -> dict:
    sections: dict[str, object] = {}
    if "nccl" in args.sections:
        sections["nccl"] = check_collectives(torch.cuda.device_count(), "nccl", args.nccl_megabytes)
    if "precision" in args.sections:
        sections["precision"] = [check_precision(s, mesh, device, args.precision_steps, args.precision_batch,
                                                 args.precision_rtol) for s in args.precision_sizes]
    if "memory_3b" in args.sections:
        cases = []
        for optimizer in args.memory_optimizers:
            cfg = train_config(args.memory_config, ["--model.backbone.load_weights", "false",
                                                    "--optimizer.type", optimizer])
            meta_policy = get_policy(cfg.model, device="meta")
            for checkpointing in (False, True):
                for batch in args.memory_batches:
                    try:
                        cases.append(check_memory_case(cfg, meta_policy, mesh, device, batch, checkpointing,
                                                       args.memory_steps, args.plan_tolerance))
                    except torch.OutOfMemoryError as err:
                        gc.collect()
                        torch.cuda.empty_cache()
                        cases.append({"optimizer": optimizer, "per_device_batch_size": batch,
                                      "activation_checkpointing": checkpointing, "status": "fail",
                                      "reason": f"out of memory: {str(err).splitlines()[0]}"})
        sections["memory_3b"] = cases
    return sections


def statuses(value) -> list[str]:
    if isinstance(value, list):
        return [s for v in value for s in statuses(v)]
    return [value["status"]]


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(GpuCheckConfig, argv)
    report: dict[str, object] = {"host": socket.gethostname(), "torch": torch.__version__,
                                 "cuda_build": torch.version.cuda, "cuda_available": torch.cuda.is_available()}
    start = time.perf_counter()
    if not torch.cuda.is_available():
        reason = (f"no CUDA device visible (torch.cuda.is_available() is False; torch {torch.__version__}, "
                  f"CUDA build {torch.version.cuda})")
        report["sections"] = {name: {"status": "skipped", "reason": reason} for name in args.sections}
        report["ran_on_gpu"] = False
    else:
        report["gpus"] = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
        ctx = init_distributed("cuda", "nccl")
        try:
            report["sections"] = gpu_report(args, ctx.device, ctx.mesh)
        finally:
            ctx.teardown()
        report["ran_on_gpu"] = True
    report["seconds"] = time.perf_counter() - start
    everything = statuses(list(report["sections"].values()))
    report["status"] = "fail" if "fail" in everything else ("skipped" if "skipped" in everything else "ok")
    if args.out:
        atomic_write_json(Path(args.out), report)
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    run_cli(main, sys.argv[1:], finalize=False)  # it starts a process group: see util.cli
