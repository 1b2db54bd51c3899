"""Start-up peak RSS per rank: the plain pretrained load (full model per rank, then shard) vs the sharded load.

    python vla_scripts/bench_load.py [--ranks 2] [--text_num_layers 8] ...

Writes a random PaliGemma of the chosen size with ``save_pretrained`` (in a child process, so this
one stays small), then runs ``torchrun --nproc_per_node <ranks>`` twice on it -- ``old``:
``get_policy`` (``from_pretrained``) then ``fully_shard``; ``new``: ``build_sharded_pretrained`` --
each rank reporting its peak RSS (``ru_maxrss``, imports included) and its RSS before the build.
Prints both per rank next to the full fp32 size of the policy (backbone + CaB embeddings and
heads, tied head counted once; last line JSON). The issue's goal: new
peak <= 0.6 x the fp32 model size per rank on 2 ranks.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from prismatic_cab.conf.bench import SIZE_FIELDS, BenchLoadConfig  # noqa: E402
from prismatic_cab.conf.experiment import parse_cli  # noqa: E402
from prismatic_cab.util.cli import run_cli  # noqa: E402


def train_config(args: BenchLoadConfig, folder: str):
    from prismatic_cab.conf.training import TrainConfig

    overrides = ["--config_path", str(ROOT / "configs" / "cab_paligemma_3b.yaml"), "--model.backbone.pretrained",
                 folder, "--model.backbone.load_weights", "true", "--model.backbone.image_token_index",
                 str(args.text_vocab_size - 1)]
    for name in SIZE_FIELDS:
        overrides += [f"--model.backbone.{name}", str(getattr(args, name))]
    return parse_cli(TrainConfig, overrides)


def rss_now() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("/proc/self/status has no VmRSS line")


def write_checkpoint(args: BenchLoadConfig) -> None:
    import torch

    from prismatic_cab.models.backbone import build_paligemma

    cfg = train_config(args, args.folder)
    cfg.model.backbone.load_weights = False
    model = build_paligemma(cfg.model.backbone, "cpu")
    model.save_pretrained(args.folder)
    del model
    from prismatic_cab.models import get_policy

    policy = get_policy(cfg.model, device="meta")  # the whole policy: backbone + CaB embeddings and heads
    size = sum(p.numel() for p in {id(p): p for p in policy.parameters()}.values()) * 4
    Path(args.folder, "fp32_bytes.json").write_text(json.dumps({"fp32_bytes": size}))
    del torch


def load_worker(args: BenchLoadConfig) -> None:
    from prismatic_cab.models import get_policy
    from prismatic_cab.training.distributed import init_distributed
    from prismatic_cab.training.fsdp import apply_fsdp
    from prismatic_cab.training.sharded_load import build_sharded_pretrained

    cfg = train_config(args, args.folder)
    ctx = init_distributed("cpu", "gloo")
    try:
        before = rss_now()
        shard = lambda policy: apply_fsdp(policy, ctx.mesh, "fp32")  # noqa: E731
        if args.role == "old":
            policy = get_policy(cfg.model, device=ctx.device)
            shard(policy)
        else:
            policy, _ = build_sharded_pretrained(cfg.model, ctx, shard)
        ctx.barrier()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        Path(args.out_dir, f"{args.role}-rank{ctx.rank}.json").write_text(json.dumps(
            {"rss_before_build_bytes": before, "peak_rss_bytes": peak, "rss_after_bytes": rss_now()}))
    finally:
        ctx.teardown()


def child_args(args: BenchLoadConfig, role: str, folder: str, out_dir: str) -> list[str]:
    out = ["--role", role, "--folder", folder, "--out_dir", out_dir]
    for name in SIZE_FIELDS:
        out += [f"--{name}", str(getattr(args, name))]
    return out


def drive(args: BenchLoadConfig) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as tmp:
        folder, out_dir = str(Path(tmp, "checkpoint")), str(Path(tmp, "figures"))
        Path(out_dir).mkdir()
        subprocess.run([sys.executable, __file__, *child_args(args, "write", folder, out_dir)], check=True, env=env)
        fp32 = json.loads(Path(folder, "fp32_bytes.json").read_text())["fp32_bytes"]
        for role in ("old", "new"):
            subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
                            str(args.ranks), __file__, *child_args(args, role, folder, out_dir)], check=True, env=env)
        ranks = {role: [json.loads(Path(out_dir, f"{role}-rank{r}.json").read_text()) for r in range(args.ranks)]
                 for role in ("old", "new")}
    gib = 2**30
    result = {"model_fp32_bytes": fp32, "model_fp32_gib": round(fp32 / gib, 3), "ranks": args.ranks,
              "sizes": {name: getattr(args, name) for name in SIZE_FIELDS}}
    for role, rows in ranks.items():
        result[role] = {"peak_rss_gib": [round(r["peak_rss_bytes"] / gib, 3) for r in rows],
                        "peak_over_model": [round(r["peak_rss_bytes"] / fp32, 3) for r in rows],
                        "startup_increment_over_model": [round((r["peak_rss_bytes"] - r["rss_before_build_bytes"])
                                                               / fp32, 3) for r in rows],
                        "rss_before_build_gib": [round(r["rss_before_build_bytes"] / gib, 3) for r in rows]}
    print(f"model {fp32 / gib:.2f} GiB fp32; peak RSS per rank: old {result['old']['peak_rss_gib']} GiB, "
          f"new {result['new']['peak_rss_gib']} GiB")
    print(json.dumps(result))
    return result


def main(argv: Sequence[str]) -> dict | None:
    args = parse_cli(BenchLoadConfig, argv)
    if args.role not in ("driver", "write", "old", "new"):
        raise ValueError(f"role: expected driver | write | old | new, got {args.role!r}")
    if args.role == "driver":
        return drive(args)
    if args.role == "write":
        write_checkpoint(args)
    else:
        load_worker(args)
    return None


if __name__ == "__main__":
    run_cli(main, sys.argv[1:], finalize=False)  # it starts a process group: see util.cli
