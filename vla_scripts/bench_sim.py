"""Testbed speed: env steps/s with rendering at 224x224, and recording steps/s (640x360 + H.264 mp4).

    python vla_scripts/bench_sim.py [--steps 2000] [--episodes 4] [--repeats 3]

Single process (one core's worth of work). Each task's figure is the best of ``--repeats`` runs
(wall clock; on a shared machine the best run is the one least disturbed by other jobs), with the
process-CPU-time rate next to it. Last line JSON.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Sequence

from prismatic_cab.conf.bench import BenchSimConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.sim import make_env, make_expert
from prismatic_cab.sim.recorder import record_episode
from prismatic_cab.util.cli import run_cli

BENCH_TASKS = ("mine:oak_log", "combat:cow", "craft:crafting_table", "combat:skeleton", "mine:obsidian",
               "smelt:cooked_chicken")


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(BenchSimConfig, argv)
    if args.repeats < 1 or args.steps < 1:
        raise ValueError(f"repeats/steps: expected >= 1, got repeats={args.repeats} steps={args.steps}")
    result = {}
    for task in BENCH_TASKS:
        walls, cpus = [], []
        for _ in range(args.repeats):
            env = make_env(task, seed=0, render_size=(224, 224), max_steps=10**9)
            expert = make_expert(env, seed=0)
            actions = [expert() for _ in range(64)]  # fixed actions: measure the env, not the expert
            start, cpu = time.perf_counter(), time.process_time()
            for i in range(args.steps):
                env.step(actions[i % len(actions)])
            walls.append(args.steps / (time.perf_counter() - start))
            cpus.append(args.steps / max(time.process_time() - cpu, 1e-9))
        result[f"env_steps_per_s_224_{task}"] = round(max(walls), 1)
        result[f"cpu_steps_per_s_224_{task}"] = round(max(cpus), 1)
    with tempfile.TemporaryDirectory() as out:
        steps, start = 0, time.perf_counter()
        for k, task in enumerate(["mine:oak_log", "combat:cow", "craft:crafting_table", "smelt:iron_ingot"]
                                 [: args.episodes]):
            steps += record_episode(task, k, out, f"bench/{k}")["steps"]
        result["record_steps_per_s_640x360_mp4"] = round(steps / (time.perf_counter() - start), 1)
    result["env_steps_per_s_224_min"] = min(v for k, v in result.items() if k.startswith("env_steps"))
    result["cpu_steps_per_s_224_min"] = min(v for k, v in result.items() if k.startswith("cpu_steps"))
    for key, value in result.items():
        print(f"{key:<48} {value}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
