"""Success rate of every testbed expert within the episode horizon (the >= 90% check).

    python vla_scripts/eval_experts.py [--seeds 50] [--tasks mine:oak_log combat:cow ...]

Prints one line per task and a JSON summary last.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from prismatic_cab.sim import TASKS, make_env, make_expert


def success(task: str, seed: int, horizon: int) -> int | None:
    env = make_env(task, seed=seed, render_size=(64, 64), max_steps=horizon)
    expert = make_expert(env)
    for _ in range(horizon):
        env.step(expert())
        if env.success_t[0] is not None:
            return env.success_t[0]
    return None


def main(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--horizon", type=int, default=600)
    parser.add_argument("--tasks", nargs="*", default=list(TASKS))
    args = parser.parse_args(argv)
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
    main(sys.argv[1:])
