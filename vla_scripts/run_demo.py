"""The main job on the embedded default: demo recordings -> build_shards -> 2-rank torchrun training -> export
-> a small evaluation of that export (dev/test banks -> E1 with CIs -> E2 closed loop -> audit plots).

    python vla_scripts/run_demo.py [--out runs/demo] [--nproc 2] [--max_steps 150]

The evaluation is deliberately small (a few short episodes: about a minute): the same commands with
the paper's sizes are in the README.

Every stage is the real entrypoint (run as a subprocess), so this is exactly what a user runs by
hand. Prints where the results are; the last line is a JSON summary.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import DemoConfig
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
    ev = evaluate(py, out, args)
    summary = {"seconds": round(time.perf_counter() - start, 1), "recordings": str(out / "recordings"),
               "episodes": data["episodes"], "shards": str(out / "shards"), "events": shards["events"],
               "train_run": str(run_dir), "metrics": str(run_dir / "metrics.jsonl"),
               "final_loss": train["last"].get("loss"), "export": str(out / "export"), "exported_step": export["step"],
               **ev}
    print("results:")
    for key in ("recordings", "shards", "train_run", "metrics", "export", "e1_table", "e2_table", "audit"):
        print(f"  {key:<10} {summary[key]}")
    print(json.dumps(summary))
    return summary


def evaluate(py: str, out: Path, args: DemoConfig) -> dict:
    """Banks of noised-expert episodes, E1 of the export (three readouts), E2 (FS vs CD) and the audit."""
    tasks = "[mine:oak_log, combat:cow, craft:crafting_table, smelt:iron_ingot]"
    small = ["--horizon", str(args.eval_horizon)]
    threads = ["--num_threads", "1"]  # a tiny model: one intra-op thread per process is fastest here
    for split in ("dev", "test"):
        stage(f"bank {split}", [py, str(HERE / "build_bank.py"), "--out", str(out / f"bank_{split}"), "--split", split,
                                "--episodes_per_task", str(args.eval_episodes_per_task), "--tasks", tasks,
                                "--behaviour", "[expert:0.05, expert:0.5]", "--workers", "2", *small])
    export = str(out / "export")
    e1 = stage("e1", [py, str(HERE / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "bank_dev"),
                      "--test_bank", str(out / "bank_test"), "--exports", f"[{export}]", "--names", "[cab]",
                      "--readouts", "[full, before, after]", "--bootstrap", "1000", "--out", str(out / "e1"),
                      "--recalibrate", "true", *threads])
    calibration = str(out / "e1" / "calibration.json")
    e2 = stage("e2", [py, str(HERE / "evaluate.py"), "--mode", "e2", "--exports", f"[{export}]", "--names", "[cab]",
                      "--calibration", calibration, "--switching", "[fs, cd]",
                      "--tasks", "[mine:oak_log+craft:crafting_table]", "--episodes_per_task", "1",
                      "--videos_per_task", "1", "--bootstrap", "1000", "--out", str(out / "e2"), *small, *threads])
    audit = stage("audit", [py, str(HERE / "evaluate.py"), "--mode", "audit", "--export", export, "--names", "[cab]",
                            "--bank", str(out / "bank_test"), "--calibration", calibration,
                            "--out", str(out / "audit"), *threads])
    print((out / "e1" / "table.md").read_text())
    print((out / "e2" / "table.md").read_text())
    return {"e1_table": e1["table"], "e2_table": e2["table"], "audit": audit["out"], "e1_f1": e1["methods"],
            "e1_frames_per_s": e1["speed"], "e2_env_steps_per_s": e2["speed"]}


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
