"""Recorded rollouts: a policy's closed-loop episodes written as VPT recordings with one sidecar each.

Why one piece: the E1 bank builder (``detection.bank_builder``) and the DAgger recorder (``dagger``) both roll a
policy out episode by episode into a resumable folder -- an episode is done once its ``<recording>.episode.json``
sidecar exists, a stop drops the recordings not yet published, and a folder started with other settings is refused.
torch is imported only where a policy runs.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from prismatic_cab.data.shards.scan import EPISODE_SIDECAR
from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.util.io import atomic_write_json


def sidecar(out: Path, recording: str) -> Path:
    """The file that marks an episode of ``out`` done (its record)."""
    return Path(out) / f"{recording}{EPISODE_SIDECAR}"


def check_settings(path: Path, settings: dict, what: str) -> None:
    """Refuse to continue a folder started with other settings (naming the fields that changed)."""
    if not path.is_file():
        return
    before = json.loads(path.read_text())
    changed = sorted(k for k in set(before) | set(settings) if before.get(k) != settings.get(k))
    if changed:
        raise ValueError(f"{path}: this {what} was started with other settings ({', '.join(changed)}: "
                         f"{[before.get(k) for k in changed]} -> {[settings.get(k) for k in changed]}); "
                         "use another --out")


def record_policy_episodes(out: Path, policy, jobs: list[dict], horizon: int | None,
                           finish: Callable[[dict, object], dict], **run_kwargs) -> None:
    """Roll ``jobs`` ({"recording", "task", "seed", ...}) out with ``policy``, each recorded to ``out/<recording>``;
    ``finish(job, result)`` gives the sidecar written once the episode's recording is published. ``run_kwargs`` go
    to ``rollout.run_episodes`` (switching, stride, batch size, a labeller, ...)."""
    from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, drop_unpublished_recordings, run_episodes

    by_key = {j["recording"]: j for j in jobs}
    recording = {}   # key -> env of an episode whose recording is not published yet

    def make_env(spec):
        env = recording[spec.key] = TestbedEnv(spec.tasks, max_steps=horizon)
        env.record_to(out, spec.key)
        return env

    def done(result, env):
        env.close()
        del recording[result.spec.key]
        atomic_write_json(sidecar(out, result.spec.key), finish(by_key[result.spec.key], result))

    specs = [EpisodeSpec(j["recording"], (j["task"],), j["seed"]) for j in jobs]
    try:
        run_episodes(policy, specs, make_env, on_done=done, **run_kwargs)
    except BaseException:
        drop_unpublished_recordings(recording.values())
        raise
