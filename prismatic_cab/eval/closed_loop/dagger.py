"""DAgger data: a trained policy's own closed-loop episodes, every step labelled by the scripted expert.

Why: behaviour cloning trains on expert states only, so a policy that drifts meets states it never saw (the
testbed's learned policies keep an inventory GUI open 31-66% of a bank episode, the experts 1-24%), and a detector
trained on expert episodes fires on exactly those rollouts (issue 18). DAgger (Ross et al., 2011) records the
states the *policy* visits and labels each with the expert's action for that state; training on them teaches
both heads what to do -- and what is not a completion -- where the policy actually goes.

Each episode runs the policy in closed loop (``rollout.run_episodes``, switching OFF, the deployed query stride) with
``make_expert(seed=episode seed, noise=label_noise, view=view)`` asked at every step (``view="observable"`` labels
with the expert that acts on what the frames show, as ``make_demo_data --view observable`` records it); the VPT
recording writes the expert's label as the line's action (``sim.recorder``), and executes it instead of the policy's
with probability ``expert_share`` per step (DAgger's beta; 0 = pure policy states). Events and t* come from the
executed episode's counters, as for any recording, so ``build_shards.py`` reads the folder as it is. Seeds are
train-split seeds (``sim.seeds``: ``base * 100000 + i``) with their own base seed; ``make_demo_data`` draws its train
seeds by another rule (``seed * 100003 + 7k + sum(ord(task))``, the study's with seed ``data_seed`` and ``data_seed +
1 + i``), and the two ranges interleave: the default base 100 (seeds 10,000,000 + i) is clear of every
``make_demo_data`` seed of base 0 .. 99 with fewer than 1,000 episodes per task (checked over every registered task);
small bases are not. ``labels="executed"`` asks no expert: every line holds the action the policy executed, so the
recording is the policy's own episode as a bank would hold it (suffix inputs that explain the next frames); for "no
event" training segments whose action targets are masked (``data.no_event_actions false``), where an expert label on
a frame it did not cause would teach the completion head an input it never meets. The folder is resumable: an
episode is done once its ``<recording>.episode.json`` sidecar exists; ``dagger.json`` (settings, per-episode outcome
and the share of steps that executed the label) is written at the end, and a rerun with other settings is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

from prismatic_cab.conf.scripts import DAGGER_LABELS
from prismatic_cab.data.tasks import get_task
from prismatic_cab.eval.closed_loop.recorded import check_settings, record_policy_episodes, sidecar
from prismatic_cab.sim.seeds import episode_seed
from prismatic_cab.util.folder_lock import hold_output_folder
from prismatic_cab.util.io import atomic_write_json

SETTINGS_FILE = "dagger_settings.json"
SUMMARY_FILE = "dagger.json"


def plan_dagger(tasks: list[str], episodes_per_task: int, seed: int) -> list[dict]:
    """The episodes (recording name, task, train-split seed) in a fixed order."""
    if episodes_per_task < 1:
        raise ValueError(f"episodes_per_task: expected an integer >= 1, got {episodes_per_task!r}")
    plan = []
    for task in tasks:
        get_task(task)
        group, target = task.split(":")
        for i in range(episodes_per_task):
            plan.append({"recording": f"{group}-{target}-d{seed}-{i:04d}", "task": task,
                         "seed": episode_seed("train", seed, i)})
    return plan


def record_dagger(out: str | Path, export: str | Path, tasks: list[str], episodes_per_task: int, seed: int,
                  expert_share: float = 0.0, label_noise: float = 0.0, horizon: int | None = None, stride: int = 4,
                  batch_size: int = 8, greedy: bool = False, greedy_actions: bool = False,
                  view: str = "privileged", labels: str = "expert", progress: bool = False) -> dict:
    """Record (or resume) the DAgger folder ``out``; returns its summary (also ``out/dagger.json``)."""
    from prismatic_cab.eval.exported.policy import EvalPolicy
    from prismatic_cab.sim.experts import make_expert

    if not 0.0 <= label_noise <= 1.0:
        raise ValueError(f"label_noise: expected a level in [0, 1], got {label_noise!r}")
    if labels not in DAGGER_LABELS:
        raise ValueError(f"labels: expected one of {list(DAGGER_LABELS)}, got {labels!r}")
    if labels == "executed" and expert_share != 0.0:
        raise ValueError(f"expert_share: expected 0 with labels 'executed' (no expert acts), got {expert_share!r}")
    out = Path(out)
    settings = {"export": str(export), "tasks": list(tasks), "episodes_per_task": episodes_per_task, "seed": seed,
                "expert_share": expert_share, "label_noise": label_noise, "horizon": horizon, "stride": stride,
                "greedy": greedy, "greedy_actions": greedy_actions, "view": view, "labels": labels}
    plan = plan_dagger(tasks, episodes_per_task, seed)
    out.mkdir(parents=True, exist_ok=True)
    with hold_output_folder(out):
        check_settings(out / SETTINGS_FILE, settings, "folder")
        atomic_write_json(out / SETTINGS_FILE, settings)
        todo = [j for j in plan if not sidecar(out, j["recording"]).is_file()]
        if todo:
            record_policy_episodes(
                out, EvalPolicy.load(export), todo, horizon,
                lambda job, result: {**job, "t_star": result.first_success[0], "length": result.length,
                                     "expert_steps": result.extra["expert_steps"] if labels == "expert" else 0},
                switching="off", stride=stride, greedy=greedy, greedy_actions=greedy_actions, seed=seed,
                batch_size=batch_size,
                expert_share=expert_share, progress=progress,
                make_labeller=None if labels == "executed" else
                lambda spec, env: make_expert(env.env, seed=spec.seed, noise=label_noise, view=view))
        episodes = [json.loads(sidecar(out, j["recording"]).read_text()) for j in plan]
        steps = sum(e["length"] for e in episodes)
        summary = {"settings": settings, "episodes": episodes,
                   "success_rate": sum(e["t_star"] is not None for e in episodes) / len(episodes),
                   "executed_expert_share": sum(e["expert_steps"] for e in episodes) / max(steps, 1)}
        atomic_write_json(out / SUMMARY_FILE, summary)
    return summary
