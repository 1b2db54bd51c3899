"""The demo's recording source until the embedded testbed records real episodes: synthetic VPT recordings.

Each episode is one recording of one task with a known first-success line (some episodes never
succeed), written in the exact VPT format, so everything downstream runs the real pipeline.
``ground_truth.json`` lists the events and episodes, so tests can check the pipeline finds them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from prismatic_cab.data.tasks import resolve_tasks
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording
from prismatic_cab.util.io import atomic_write_json

DEFAULT_DEMO_TASKS = ("mine:oak_log", "combat:cow", "craft:crafting_table", "smelt:iron_ingot")


def episode_specs(tasks: list[str], episodes_per_task: int, seed: int) -> list[tuple[str, SyntheticSpec, int | None]]:
    """(task, spec, t_star or None) per episode, a pure function of the arguments."""
    out = []
    for task in resolve_tasks(tasks):
        for k in range(episodes_per_task):
            rng = np.random.default_rng([seed, k, sum(map(ord, task.task_id))])
            lines = int(rng.integers(90, 140))
            success = bool(rng.random() < 0.9)
            t_star = int(rng.integers(25, lines - 15)) if success else None
            start = int(rng.integers(0, 3))
            name = f"demo/{task.group}-{task.target}-{k:03d}-20260101-{k % 24:02d}0000"
            gui = (max(0, (t_star or 60) - 20), (t_star or 60) + 5) if task.group in ("craft", "smelt") else None
            increments = {task.stat_key: [t_star, t_star + 7] if t_star is not None else []}
            spec = SyntheticSpec(name, num_lines=lines, increments=increments, start_values={task.stat_key: start},
                                 gui_lines=gui, attack_stuck=k % 5 == 0, scroll_hotbar_at=10 if k % 3 == 0 else None,
                                 extra_frame=k % 2 == 0, seed=int(rng.integers(1 << 30)))
            out.append((task.task_id, spec, t_star))
    return out


def _write(args) -> None:
    out, spec = args
    write_synthetic_recording(out, spec)


def make_demo_recordings(out: str | Path, tasks: list[str], episodes_per_task: int, seed: int, workers: int = 1,
                         progress: bool = False) -> dict:
    from tqdm import tqdm

    out = Path(out)
    specs = episode_specs(tasks or list(DEFAULT_DEMO_TASKS), episodes_per_task, seed)
    jobs = [(str(out), spec) for _, spec, _ in specs]
    if workers > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for _ in tqdm(pool.imap_unordered(_write, jobs), total=len(jobs), desc="record", disable=not progress):
                pass
    else:
        for job in tqdm(jobs, desc="record", disable=not progress):
            _write(job)
    truth = {"events": [[spec.name, task, t] for task, spec, t in specs if t is not None],
             "episodes": [{"recording": spec.name, "task": task, "success": t is not None} for task, spec, t in specs],
             "source": "synthetic"}
    atomic_write_json(out / "ground_truth.json", truth)
    return truth
