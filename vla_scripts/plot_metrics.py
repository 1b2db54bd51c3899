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
from dataclasses import dataclass, field
from pathlib import Path

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.validation import require, require_choice
from prismatic_cab.training.curves import plot_runs
from prismatic_cab.util.cli import run_cli


@dataclass
class PlotConfig:
    run_dirs: list[str] = field(default_factory=list)  # training run dirs (each with a metrics.jsonl)
    names: list[str] = field(default_factory=list)     # legend names (default: the run dirs' folder names)
    out: str = ""                        # PNG path (default: RUN_DIR/curves.png for one run, else required)
    x: str = "step"                      # step | minutes (the training loop's own clock, dev passes included)
    title: str = ""

    def __post_init__(self) -> None:
        require(bool(self.run_dirs), "run_dirs", "one or more training run dirs", self.run_dirs)
        require(not self.names or len(self.names) == len(self.run_dirs), "names", "one name per run dir",
                self.names)
        require(bool(self.out) or len(self.run_dirs) == 1, "out", "a PNG path when plotting several runs", self.out)
        require_choice(self.x, "x", ("step", "minutes"))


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
