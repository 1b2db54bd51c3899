"""The main job on the embedded default: demo recordings -> build_shards -> 2-rank torchrun training -> export.

    python vla_scripts/run_demo.py [--out runs/demo] [--nproc 2] [--max_steps 150]

Every stage is the real entrypoint (run as a subprocess), so this is exactly what a user runs by
hand. Prints where the results are; the last line is a JSON summary.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.util.cli import run_cli

HERE = Path(__file__).resolve().parent


def stage(name: str, cmd: list[str]) -> dict:
    print(f"== {name}: {' '.join(cmd)}", flush=True)
    start = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"demo stage '{name}' failed with exit code {proc.returncode}")
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "{}"
    print(f"   done in {time.perf_counter() - start:.1f}s", flush=True)
    return json.loads(last)


@dataclass
class DemoConfig:
    out: str = "runs/demo"               # recordings/, shards/, train/, export/ go here
    nproc: int = 2                       # torchrun ranks
    max_steps: int = 150
    episodes_per_task: int = 8
    model_config: str = str(HERE.parent / "configs" / "cab_tiny.yaml")  # the experiment config to train


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(DemoConfig, argv)
    out = Path(args.out)
    py = sys.executable
    start = time.perf_counter()
    data = stage("recordings", [py, str(HERE / "make_demo_data.py"), "--out", str(out / "recordings"),
                                "--episodes_per_task", str(args.episodes_per_task), "--seed", "0", "--workers", "2"])
    shards = stage("shards", [py, str(HERE / "build_shards.py"), "--input", str(out / "recordings"),
                              "--output", str(out / "shards"), "--workers", "2"])
    run_dir = out / "train"
    resume = ["--resume", "true"] if (run_dir / "checkpoints" / "latest").exists() else []
    train = stage("train", [py, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={args.nproc}",
                            str(HERE / "train.py"), "--config_path", args.model_config,
                            "--data_root", str(out / "shards"),
                            "--run_dir", str(run_dir), "--max_steps", str(args.max_steps), "--global_batch_size", "8",
                            "--per_device_batch_size", "2", "--save_interval", str(max(1, args.max_steps // 2)),
                            "--optimizer.lr", "3e-4", "--data.num_workers", "1", *resume])
    export = stage("export", [py, str(HERE / "export.py"), "--checkpoint", str(run_dir / "checkpoints" / "latest"),
                              "--out", str(out / "export")])
    summary = {"seconds": round(time.perf_counter() - start, 1), "recordings": str(out / "recordings"),
               "episodes": data["episodes"], "shards": str(out / "shards"), "events": shards["events"],
               "train_run": str(run_dir), "metrics": str(run_dir / "metrics.jsonl"),
               "final_loss": train["last"].get("loss"), "export": str(out / "export"), "exported_step": export["step"]}
    print("results:")
    for key in ("recordings", "shards", "train_run", "metrics", "export"):
        print(f"  {key:<10} {summary[key]}")
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
