"""Success rate of every testbed expert within the episode horizon (the >= 90% check).

    python vla_scripts/eval_experts.py [--seeds 50] [--tasks '[mine:oak_log, combat:cow]']

Prints one line per task and a JSON summary last.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.sim import TASKS, make_env, make_expert
from prismatic_cab.util.cli import run_cli


def success(task: str, seed: int, horizon: int) -> int | None:
    env = make_env(task, seed=seed, render_size=(64, 64), max_steps=horizon)
    expert = make_expert(env)
    for _ in range(horizon):
        env.step(expert())
        if env.success_t[0] is not None:
            return env.success_t[0]
    return None


@dataclass
class EvalExpertsConfig:
    seeds: int = 50                      # episodes per task (seeds 10000..)
    horizon: int = 600
    tasks: list[str] = field(default_factory=lambda: list(TASKS))


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(EvalExpertsConfig, argv)
    report = {}
    for task in args.tasks:
        times = [success(task, 10_000 + s, args.horizon) for s in range(args.seeds)]
        ok = [t for t in times if t is not None]
        report[task] = {"success_rate": len(ok) / len(times), "median_t_star": float(np.median(ok)) if ok else None}
        print(f"{task:<24} {len(ok):>3}/{len(times)}  median t* {report[task]['median_t_star']}", flush=True)
    worst = min(r["success_rate"] for r in report.values())
    print(json.dumps({"seeds": args.seeds, "horizon": args.horizon, "worst_success_rate": worst, "tasks": report}))
    return report


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
