"""Demo recordings from the testbed: expert episodes per task, written in parallel, plus ground truth."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

from tqdm import tqdm

from prismatic_cab.sim.recorder import record_episode
from prismatic_cab.sim.seeds import check_seed
from prismatic_cab.sim.tasks import TASKS
from prismatic_cab.util.io import atomic_write_json

DEFAULT_DEMO_TASKS = ("mine:oak_log", "combat:cow", "craft:crafting_table", "smelt:iron_ingot")


def _job(args) -> dict:
    out, task, seed, name = args
    return record_episode(task, seed, out, name)


def make_demo_recordings(out: str | Path, tasks: list[str] | None, episodes_per_task: int, seed: int,
                         workers: int = 1, progress: bool = False) -> dict:
    tasks = list(tasks or DEFAULT_DEMO_TASKS)
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        raise ValueError(f"tasks: unknown testbed task(s) {unknown}; expected ids from {list(TASKS)}")
    jobs = []
    for task in tasks:
        for k in range(episodes_per_task):
            episode_seed = check_seed(seed * 100_003 + k * 7 + sum(map(ord, task)), "train")
            group, target = task.split(":")
            jobs.append((str(out), task, episode_seed, f"testbed/{group}-{target}-s{seed}-{k:04d}"))
    if workers > 1:
        with mp.get_context("spawn").Pool(workers) as pool:
            results = list(tqdm(pool.imap(_job, jobs), total=len(jobs), desc="record", disable=not progress))
    else:
        results = [_job(j) for j in tqdm(jobs, desc="record", disable=not progress)]
    truth = {"events": [e for r in results for e in r["events"]],
             "episodes": [{"recording": r["recording"], "task": r["task"], "success": r["success"],
                           "t_star": r["t_star"], "steps": r["steps"]} for r in results],
             "source": "testbed"}
    atomic_write_json(Path(out) / "ground_truth.json", truth)
    return truth
