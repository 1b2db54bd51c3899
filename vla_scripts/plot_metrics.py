"""Draw a run's training and held-out dev curves (``metrics.jsonl``) in one PNG; several runs side by side.

    python vla_scripts/plot_metrics.py runs/demo/train                       # -> runs/demo/train/curves.png
    python vla_scripts/plot_metrics.py --run_dirs '[runs/a, runs/b]' --x minutes --out sweep.png

Leading arguments that are not flags are run dirs (``plot_metrics.py RUN_DIR``); the rest are the
config's fields, parsed like every script's. Curves: training loss, dev loss, dev window AUROC of the
completion score, dev BPT accuracy at position 0 (``prismatic_cab.training.curves``).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import PlotConfig
from prismatic_cab.training.curves import plot_runs
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    argv = list(argv)
    leading = []
    while argv and not argv[0].startswith("--"):
        leading.append(argv.pop(0))
    if leading:
        argv = ["--run_dirs", "[" + ", ".join(leading) + "]", *argv]
    cfg = parse_cli(PlotConfig, argv)
    missing = [d for d in cfg.run_dirs if not (Path(d) / "metrics.jsonl").exists()]
    if missing:
        raise FileNotFoundError(f"run_dirs: no metrics.jsonl in {missing}")
    names = cfg.names or [Path(d).name for d in cfg.run_dirs]
    out = plot_runs(dict(zip(names, cfg.run_dirs)), cfg.out or Path(cfg.run_dirs[0]) / "curves.png", cfg.x, cfg.title)
    summary = {"out": str(out), "runs": dict(zip(names, cfg.run_dirs))}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
