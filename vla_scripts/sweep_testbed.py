"""The testbed backbone sweep (issue 18): model size x data volume, held-out curves against CPU-minutes.

    python vla_scripts/sweep_testbed.py --out runs/sweep --data '{d24: S24, d96: S96}' \
        --data_112 '{d24: S24_112, d96: S96_112}' --dev_shards DEV224 --dev_shards_112 DEV112 --minutes 8

Every setting trains ``configs/testbed/cab.yaml`` with the same seed, batch, optimizer and dev pass
(``--dev_examples`` fixed examples of the held-out shards every ``--dev_interval`` steps) for the same
wall-clock budget of this box (``--minutes``: ``max_steps`` is set from a short timing run of the
setting, so every run ends its cosine schedule), one after another (never side by side: the curves'
minutes are the box's). Settings are ``SETTINGS`` below: the published tiny model (224 px, patch 32,
frozen random vision tower), the registered ``paligemma-testbed`` (112 px, patch 14, trained 4-layer
vision tower, wider decoder) and ``paligemma-tiny-wide`` (the tiny model's 224 px / patch 32 at twice its width,
vision trained), each on each data volume (``--models`` picks some). Writes ``OUT/<setting>/`` (run dirs),
``OUT/curves_minutes.png`` (training loss, dev loss, dev window AUROC, dev position-0 BPT accuracy vs
minutes), ``OUT/summary.json`` and ``OUT/summary.md`` (per setting: steps, samples/s, FLOP efficiency
against this box's fp32 matmul measured in the same run, last dev metrics). Last line: JSON.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.bench import SWEEP_MODELS as MODELS
from prismatic_cab.conf.bench import SweepConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.training.curves import plot_runs, read_metrics
from prismatic_cab.util.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]


def train_command(cfg: SweepConfig, model: str, volume: str, run_dir: Path, steps: int) -> list[str]:
    overrides, size = MODELS[model]
    data = cfg.data[volume] if size == 224 else cfg.data_112[volume]
    dev = cfg.dev_shards if size == 224 else cfg.dev_shards_112
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={cfg.nproc}",
            str(ROOT / "vla_scripts" / "train.py"), "--config_path", str(ROOT / "configs" / "testbed" / "cab.yaml"),
            *overrides, "--data_root", data, "--run_dir", str(run_dir), "--max_steps", str(steps),
            "--save_interval", "0", "--log_interval", str(max(1, steps // 40)), "--dev_shards", dev,
            "--dev_interval", str(max(1, steps // cfg.dev_passes)), "--dev_examples", str(cfg.dev_examples),
            "--overwrite", "true", *cfg.extra]


def run(cmd: list[str], log: Path) -> None:
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)
    if proc.returncode != 0:
        raise ValueError(f"{' '.join(cmd[:8])} ... failed ({proc.returncode}); see {log}")


def seconds_per_step(cfg: SweepConfig, model: str, volume: str, folder: Path) -> float:
    """Median step time of a short run of the setting (no dev pass worth counting: one at its last step)."""
    run_dir = folder / "timing"
    cmd = train_command(cfg, model, volume, run_dir, cfg.timing_steps)
    run(cmd[:cmd.index("--dev_shards")] + ["--log_interval", "1", "--overwrite", "true", *cfg.extra],
        folder / "timing.log")
    times = [r["step_time_s"] for r in read_metrics(run_dir).train[2:]]   # the first steps warm up
    return statistics.median(times)


def summarize(name: str, run_dir: Path, wall: float) -> dict:
    history = read_metrics(run_dir)
    train, dev = history.train, history.dev
    last = dev[-1] if dev else {}
    median = lambda key: statistics.median(r[key] for r in train if key in r) if train else None  # noqa: E731
    return {"setting": name, "steps": train[-1]["step"] if train else 0, "wall_minutes": round(wall / 60, 2),
            "loop_minutes": round(train[-1]["minutes"], 2) if train else None,
            "samples_per_s": median("samples_per_s"), "flops_efficiency": median("flops_efficiency"),
            "achieved_gflops": (median("achieved_flops_per_s") or 0) / 1e9,
            "matmul_gflops": (median("matmul_flops_per_s") or 0) / 1e9,
            "final_loss": train[-1].get("loss") if train else None, "dev_loss": last.get("dev_loss"),
            "dev_loss_bpt": last.get("dev_loss_bpt"), "dev_window_auroc": last.get("dev_window_auroc"),
            "best_dev_window_auroc": max((r["dev_window_auroc"] for r in dev if r.get("dev_window_auroc") is not None),
                                        default=None),
            "dev_bpt_acc_pos0": last.get("dev_bpt_acc_pos0"), "run_dir": str(run_dir)}


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(SweepConfig, argv)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for model in cfg.models:
        for volume in cfg.data:
            name = f"{model}_{volume}"
            folder = out / name
            folder.mkdir(exist_ok=True)
            done = folder / "summary.json"
            if done.exists():                       # a stopped sweep resumes: finished settings are kept
                rows.append(json.loads(done.read_text()))
                continue
            per_step = seconds_per_step(cfg, model, volume, folder)
            steps = max(cfg.dev_passes, int(cfg.minutes * 60 / per_step))
            start = time.perf_counter()
            run(train_command(cfg, model, volume, folder / "run", steps), folder / "train.log")
            row = {**summarize(name, folder / "run", time.perf_counter() - start), "timing_s_per_step": per_step}
            done.write_text(json.dumps(row, indent=1))
            rows.append(row)
    plot_runs({r["setting"]: r["run_dir"] for r in rows}, out / "curves_minutes.png", "minutes",
              f"testbed sweep: cab, {cfg.minutes:g} min of this box per setting")
    plot_runs({r["setting"]: r["run_dir"] for r in rows}, out / "curves_steps.png", "step")
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    lines = ["| setting | steps | samples/s | FLOP efficiency (vs fp32 matmul) | dev loss | dev BPT loss | "
             "dev window AUROC (last / best) | dev BPT acc pos 0 |", "|---|---|---|---|---|---|---|---|"]
    fmt = lambda x, d=3: "n/a" if x is None else f"{x:.{d}f}"  # noqa: E731
    for r in rows:
        lines.append(f"| {r['setting']} | {r['steps']} | {fmt(r['samples_per_s'], 1)} | {fmt(r['flops_efficiency'])} | "
                     f"{fmt(r['dev_loss'])} | {fmt(r['dev_loss_bpt'])} | {fmt(r['dev_window_auroc'])} / "
                     f"{fmt(r['best_dev_window_auroc'])} | {fmt(r['dev_bpt_acc_pos0'])} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    summary = {"out": str(out), "settings": [r["setting"] for r in rows], "summary": str(out / "summary.md")}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
