"""Success rate of every testbed expert within the episode horizon (the >= 90% check), singles and composites.

    python vla_scripts/eval_experts.py [--seeds 50] [--tasks '[mine:oak_log, combat:cow]']
        [--composites '[mine:oak_log>craft:stick]'] [--noise 0.1] [--workers 2]

Singles run for 600 steps and succeed at their stat's first increase. Composites run for 1800
steps with an oracle switch: when the active subtask's first success happens, the next one is set
active; an episode succeeds when every subtask has succeeded (t* is the last subtask's first
success). ``--noise`` is the experts' behaviour-noise level (``make_expert(env, noise=...)``).
``--tasks '[]'`` or ``--composites '[]'`` skips that half. Prints one line per task and a JSON
summary (per task, and mean/min per group with composites as one group) last.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
from collections.abc import Sequence

import numpy as np

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import EvalExpertsConfig
from prismatic_cab.sim import COMPOSITES, TASKS, make_env, make_expert
from prismatic_cab.util.cli import run_cli

SEED0 = 10_000


def run_episode(tasks: tuple[str, ...], seed: int, horizon: int, noise: float = 0.0) -> int | None:
    """The last subtask's first-success step with an oracle switch, or None if not all succeeded in time."""
    env = make_env(list(tasks) if len(tasks) > 1 else tasks[0], seed=seed, render_size=(64, 64), max_steps=horizon)
    expert = make_expert(env, noise=noise)
    for _ in range(horizon):
        env.step(expert())
        if env.success_t[env.active] is not None:
            if env.active == len(tasks) - 1:
                return env.success_t[-1]
            env.set_active(env.active + 1)
    return None


def success(task: str, seed: int, horizon: int, noise: float = 0.0) -> int | None:
    return run_episode((task,), seed, horizon, noise)


def _job(args) -> int | None:
    return run_episode(*args)


def parse_composite(spec: str) -> tuple[str, ...]:
    parts = tuple(spec.split(">"))
    if parts not in COMPOSITES:
        raise ValueError(f"composites: unknown composite {spec!r}; expected 'A>B', one of "
                         f"{['>'.join(k) for k in COMPOSITES]}")
    return parts


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(EvalExpertsConfig, argv)
    unknown = [t for t in args.tasks if t not in TASKS]
    if unknown:
        raise ValueError(f"tasks: unknown testbed task(s) {unknown}; expected ids from {list(TASKS)}")
    if not 0.0 <= args.noise <= 1.0:
        raise ValueError(f"noise: {args.noise} is not in [0, 1]")
    plan = [((t,), args.horizon, t) for t in args.tasks]
    plan += [(parse_composite(c), args.composite_horizon, c) for c in args.composites]
    jobs = [(tasks, SEED0 + s, horizon, args.noise) for tasks, horizon, _ in plan for s in range(args.seeds)]
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            times = pool.map(_job, jobs, chunksize=max(1, args.seeds // 2))
    else:
        times = [_job(j) for j in jobs]
    report = {}
    for k, (_, horizon, name) in enumerate(plan):
        ts = times[k * args.seeds:(k + 1) * args.seeds]
        ok = [t for t in ts if t is not None]
        report[name] = {"success_rate": len(ok) / len(ts), "median_t_star": float(np.median(ok)) if ok else None,
                        "horizon": horizon}
        print(f"{name:<44} {len(ok):>3}/{len(ts)}  median t* {report[name]['median_t_star']}", flush=True)
    worst = min((r["success_rate"] for r in report.values()), default=None)
    groups: dict[str, list[float]] = {}
    for name, r in report.items():
        groups.setdefault("composite" if ">" in name else name.split(":")[0], []).append(r["success_rate"])
    summary = {g: {"mean": round(float(np.mean(v)), 4), "min": min(v), "n": len(v)} for g, v in groups.items()}
    for g, v in summary.items():
        print(f"{g:<12} mean {v['mean']:.3f}  min {v['min']:.2f}  ({v['n']} tasks)")
    print(json.dumps({"seeds": args.seeds, "noise": args.noise, "worst_success_rate": worst, "groups": summary,
                      "tasks": report}))
    return report


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
