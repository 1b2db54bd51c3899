"""Write demo recordings in the VPT contractor format plus ``ground_truth.json``.

    python vla_scripts/make_demo_data.py --out runs/demo/recordings --episodes_per_task 8 --seed 0 \
        [--tasks '[mine:oak_log, combat:cow]'] [--workers 2] [--noise 0.1]

Source: expert episodes of the embedded testbed (``prismatic_cab.sim``), recorded as VPT data.
``--noise eps`` adds the experts' behaviour noise (recoveries, hesitations; 0 = the noiseless expert).
``--full_horizon true`` records all 600 steps of every episode, as an evaluation bank does (issue 18's flag).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.validation import require
from prismatic_cab.sim.demo_data import make_demo_recordings
from prismatic_cab.util.cli import run_cli


@dataclass
class DemoDataConfig:
    out: str = ""                        # output folder of recordings
    episodes_per_task: int = 8
    seed: int = 0
    tasks: list[str] = field(default_factory=list)  # task ids; empty = the demo's default four
    workers: int = 1
    noise: float = 0.0                   # expert behaviour-noise level in [0, 1]; 0 = noiseless (as before)
    split: str = "train"                 # train | dev: which seed range (dev: held-out shards for the dev curves)
    full_horizon: bool = False           # record all 600 steps (the expert idles after success, as in a bank)

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "an output folder", self.out)
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.workers >= 1, "workers", "an integer >= 1", self.workers)
        require(0.0 <= self.noise <= 1.0, "noise", "a behaviour-noise level in [0, 1]", self.noise)
        require(self.split in ("train", "dev"), "split", "one of ['train', 'dev']", self.split)


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(DemoDataConfig, argv)
    truth = make_demo_recordings(cfg.out, cfg.tasks, cfg.episodes_per_task, cfg.seed, cfg.workers,
                                 progress=sys.stderr.isatty(), noise=cfg.noise, purpose=cfg.split,
                                 full_horizon=cfg.full_horizon)
    summary = {"out": cfg.out, "episodes": len(truth["episodes"]), "events": len(truth["events"]),
               "noise": cfg.noise, "successes": sum(bool(e["success"]) for e in truth["episodes"])}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
