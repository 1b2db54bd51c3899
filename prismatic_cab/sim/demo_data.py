"""Demo recordings from the testbed: expert episodes per task, written in parallel, plus ground truth.

``noise`` (default 0: exactly the noiseless expert of ``record_episode``) is the experts' behaviour-noise
level (``prismatic_cab.sim.experts.noise``): random actions and wandering spells, i.e. recoveries and
hesitations, so training data is not only perfect demonstrations (issue 11). Seeds stay in the train range.
``full_horizon`` (issue 18's flag; default off: an episode ends once the expert is done) records every episode
for the full 600 steps, the expert idling after success, as the evaluation banks' expert episodes do, so
training sees the long post-event stretch and the failures a bank holds.

Every recording gets the ``<recording>.episode.json`` sidecar a bank's or DAgger's rollout gets (its task, seed,
t*), so an eventless expert episode can be a "no event" segment of its own instruction
(``build_shards.py --crop.negative_tasks recorded``) as a failing policy rollout can.
"""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

from tqdm import tqdm

from prismatic_cab.data.shards.scan import EPISODE_SIDECAR
from prismatic_cab.sim.env import make_env
from prismatic_cab.sim.experts import make_expert
from prismatic_cab.sim.experts.base import VIEWS
from prismatic_cab.sim.recorder import EpisodeRecorder, record_episode
from prismatic_cab.sim.seeds import SEED_RANGES, check_seed
from prismatic_cab.sim.tasks import TASKS
from prismatic_cab.util.io import atomic_write_json

DEFAULT_DEMO_TASKS = ("mine:oak_log", "combat:cow", "craft:crafting_table", "smelt:iron_ingot")
#: what a recording's lines hold: the executed actions (the default), the expert's intended ones where its noise
#: acted, or on every line the intended action without the expert's motion jitter ("steady")
LABELS = ("executed", "intended", "steady")


def record_noisy_episode(task: str, seed: int, out_dir: str | Path, name: str, noise: float,
                         max_steps: int = 600, full_horizon: bool = False, labels: str = "executed",
                         view: str = "privileged") -> dict:
    """``record_episode`` with a noised expert (``make_expert(env, seed=seed, noise=noise)``).

    ``labels="intended"`` writes, on the lines where the noise acted, the expert's own action for that state
    (``Expert.intended_action``) instead of the one executed: the same episode, behaviour-cloning targets without the
    noise (DART-style). ``labels="steady"`` writes on every line the intended action with the motion jitter of its
    turns and cursor moves dropped too (``intended_action(steady=True)``): camera targets that are a function of
    the state, which the greedy mode of a behaviour-cloned camera head can follow. A line's frame and state are the
    executed episode's either way."""
    if labels not in LABELS:
        raise ValueError(f"labels: expected one of {list(LABELS)}, got {labels!r}")
    env = make_env(task, seed=seed, render_size=(640, 360), max_steps=max_steps, draw_cursor=False)
    expert = make_expert(env, seed=seed + 7919, noise=noise, view=view)   # the noiseless expert's default seed
    recorder = EpisodeRecorder(env, out_dir, name)
    try:
        for _ in range(max_steps):
            intended = expert.intended_action(steady=labels == "steady") if labels != "executed" else None
            action = expert()
            label = intended if intended is not None and (labels == "steady" or expert.noise.acted) else None
            _, _, terminated, truncated, _ = recorder.step(action, label=label)
            if (expert.done and not full_horizon) or terminated or truncated:
                break
    except BaseException:
        recorder.abort()
        raise
    recorder.close()
    return {"recording": name, "task": task, "success": env.success_t[0] is not None, "t_star": env.success_t[0],
            "events": recorder.events(), "steps": recorder.writer.num_lines}


def _job(args) -> dict:
    out, task, seed, name, noise, full_horizon, labels, view = args
    if noise == 0 and labels != "steady":   # the noiseless expert: every action is the intended one
        return record_episode(task, seed, out, name, full_horizon=full_horizon, view=view)
    return record_noisy_episode(task, seed, out, name, noise, full_horizon=full_horizon, labels=labels, view=view)


def make_demo_recordings(out: str | Path, tasks: list[str] | None, episodes_per_task: int, seed: int,
                         workers: int = 1, progress: bool = False, noise: float = 0.0, purpose: str = "train",
                         full_horizon: bool = False, labels: str = "executed", view: str = "privileged") -> dict:
    """Record ``episodes_per_task`` expert episodes per task; ``purpose`` "dev" draws the seeds from the dev range
    (held-out shards for the trainer's dev curves: no layout of any training episode) and names them ``-dev-``.
    ``view``: whether the expert acts on what a player cannot see (``sim.experts.base``)."""
    if purpose not in ("train", "dev"):
        raise ValueError(f"split: expected 'train' or 'dev', got {purpose!r}")
    offset = SEED_RANGES[purpose][0]
    tag = "" if purpose == "train" else "-dev"
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0.0 <= float(noise) <= 1.0:
        raise ValueError(f"noise: expected a behaviour-noise level in [0, 1], got {noise!r}")
    if labels not in LABELS:
        raise ValueError(f"labels: expected one of {list(LABELS)}, got {labels!r}")
    if view not in VIEWS:
        raise ValueError(f"view: expected one of {list(VIEWS)}, got {view!r}")
    tasks = list(tasks or DEFAULT_DEMO_TASKS)
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        raise ValueError(f"tasks: unknown testbed task(s) {unknown}; expected ids from {list(TASKS)}")
    jobs = []
    for task in tasks:
        for k in range(episodes_per_task):
            episode_seed = check_seed(offset + seed * 100_003 + k * 7 + sum(map(ord, task)), purpose)
            group, target = task.split(":")
            jobs.append((str(out), task, episode_seed, f"testbed/{group}-{target}{tag}-s{seed}-{k:04d}",
                         float(noise), bool(full_horizon), labels, view))
    if workers > 1:
        with mp.get_context("spawn").Pool(workers) as pool:
            results = list(tqdm(pool.imap(_job, jobs), total=len(jobs), desc="record", disable=not progress))
    else:
        results = [_job(j) for j in tqdm(jobs, desc="record", disable=not progress)]
    episodes = [{"recording": r["recording"], "task": r["task"], "success": r["success"], "t_star": r["t_star"],
                 "steps": r["steps"]} for r in results]
    for job, episode in zip(jobs, episodes):
        atomic_write_json(Path(out) / f"{episode['recording']}{EPISODE_SIDECAR}",
                          {**episode, "seed": job[2], "noise": float(noise)})
    truth = {"events": [e for r in results for e in r["events"]], "episodes": episodes,
             "source": "testbed", "noise": float(noise), "labels": labels, "view": view}
    atomic_write_json(Path(out) / "ground_truth.json", truth)
    return truth
