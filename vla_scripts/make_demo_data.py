"""Write demo recordings in the VPT contractor format plus ``ground_truth.json``.

    python vla_scripts/make_demo_data.py --out runs/demo/recordings --episodes_per_task 8 --seed 0 \
        [--tasks '[mine:oak_log, combat:cow]'] [--workers 2] [--noise 0.1]

Source: expert episodes of the embedded testbed (``prismatic_cab.sim``), recorded as VPT data.
``--noise eps`` adds the experts' behaviour noise (recoveries, hesitations; 0 = the noiseless expert).
``--full_horizon true`` records all 600 steps of every episode, as an evaluation bank does (issue 18's flag).
``--labels intended`` writes, on the lines where the noise acted, the expert's own action for that state instead of
the executed one (DART-style behaviour-cloning targets; same episodes, same frames; issue 18's flag, off by default);
``--labels steady`` writes on every line the expert's intended action without its motion jitter (N(0, 1.2) degrees of
yaw per turn, a random cursor gain): camera targets that are a function of the state.
``--view observable`` records an expert whose actions follow from what the frames show: it searches for a target
out of view (a fixed turn) instead of turning straight to it, and holds attack on a mob in the crosshair instead of
timing it by the unseen cooldown (issue 18's flag, off by default).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import DemoDataConfig
from prismatic_cab.sim.demo_data import make_demo_recordings
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(DemoDataConfig, argv)
    truth = make_demo_recordings(cfg.out, cfg.tasks, cfg.episodes_per_task, cfg.seed, cfg.workers,
                                 progress=sys.stderr.isatty(), noise=cfg.noise, purpose=cfg.split,
                                 full_horizon=cfg.full_horizon, labels=cfg.labels, view=cfg.view)
    summary = {"out": cfg.out, "episodes": len(truth["episodes"]), "events": len(truth["events"]),
               "noise": cfg.noise, "labels": cfg.labels, "view": cfg.view,
               "successes": sum(bool(e["success"]) for e in truth["episodes"])}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
