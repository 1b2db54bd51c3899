"""E2: closed-loop evaluation of exports with switching enabled, resumable, with videos.

For every export and switching mode (``fs`` fixed schedule, ``cd`` the calibrated CaB-When
wrapper; ``rollout`` defines both), single tasks run to T_max 600 and composites to 1800. Episode
i of a task gets the seed ``episode_seed("e2", seed, i)`` (the test side, apart from the bank's
seeds). Each finished episode is appended as one line to ``episodes.jsonl`` (written and flushed
at once), so a killed evaluation resumes without redoing finished episodes; a torn last line of a
killed run is dropped on resume. The first ``videos_per_task`` episodes of each task (per export and
mode) are kept as VPT recordings under ``videos/``. ``results.json`` and ``table.md`` are
recomputed from ``episodes.jsonl`` at the end. An episode ends at its horizon or as soon as every
sub-task has succeeded (nothing later changes its outcome).

Timing (Premature / Overrun / Hit) is judged against the paper's *offline* completion time t*:
for each export and composite episode seed, a reference rollout with switching OFF (same seed,
same control, no video) runs until sub-task 1 first succeeds or the horizon; its step is the
episode's ``t_star`` (null: never). References are appended to ``reference.jsonl`` and resume
the same way; they are run once per export and shared by its switching modes.

``control="scripted"`` (beyond the paper; isolates *when*): the testbed's scripted expert (noise
``expert_noise``) acts and follows the active sub-instruction; the export only supplies the
completion scores that the CD wrapper switches by. A folder holds one control: records of the
other are refused on resume.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from prismatic_cab.data.tasks import COMPOSITES, TASKS
from prismatic_cab.eval.calibration import CalibrationFile
from prismatic_cab.eval.envs import TestbedEnv
from prismatic_cab.eval.learnable_readout import LearnableReadout
from prismatic_cab.eval.policy import EvalPolicy
from prismatic_cab.eval.rollout import EpisodeSpec, run_episodes
from prismatic_cab.sim.seeds import episode_seed
from prismatic_cab.util.io import append_text

EPISODES_FILE = "episodes.jsonl"
REFERENCE_FILE = "reference.jsonl"
ENVIRONMENTS = ("testbed", "minestudio")
CONTROLS = ("learned", "scripted")


def resolve_task_sets(tasks: str | list) -> list[tuple[str, ...]]:
    """``single`` | ``composite`` | a list of task ids and ``A+B`` composites -> task tuples."""
    if tasks == "single":
        return [(t,) for t, task in sorted(TASKS.items()) if task.single]
    if tasks == "composite":
        return [tuple(pair) for pair in COMPOSITES]
    if isinstance(tasks, str):
        tasks = [tasks]
    out = []
    for entry in tasks:
        parts = tuple(str(entry).split("+"))
        for p in parts:
            if p not in TASKS:
                raise ValueError(f"tasks: unknown task {p!r} in {entry!r}; expected ids like 'mine:oak_log' "
                                 "or composites like 'mine:oak_log+craft:crafting_table'")
        if len(parts) > 1 and parts not in {tuple(c) for c in COMPOSITES}:
            known = ["+".join(c) for c in COMPOSITES]
            raise ValueError(f"tasks: {entry!r} is not one of the registry's composites {known}")
        out.append(parts)
    return out


def plan_episodes(name: str, switching: str, task_sets: list[tuple[str, ...]], episodes_per_task: int,
                  seed: int) -> list[EpisodeSpec]:
    return [EpisodeSpec(f"{name}|{switching}|{'+'.join(ts)}|{i:04d}", ts, episode_seed("e2", seed, i))
            for ts in task_sets for i in range(episodes_per_task)]


def read_finished(path: Path) -> list[dict]:
    """Finished episode records; a torn last line (a run killed mid-write) is cut off the file."""
    if not path.is_file():
        return []
    data = path.read_bytes()
    records, good = [], 0
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: line {len(records) + 1} is not JSON ({err})") from None
        good += len(line)
    if good < len(data):
        with open(path, "r+b") as f:
            f.truncate(good)
    return records


def run_e2(exports: list[str], out: str | Path, *, calibration: str | None, switching: list[str],
           tasks: str | list = "single", episodes_per_task: int = 10, names: list[str] | None = None,
           readout: str = "full", stride: int = 4, greedy: bool = False, seed: int = 0, batch_size: int = 8,
           videos_per_task: int = 2, horizon: int | None = None, env: str = "testbed",
           control: str = "learned", expert_noise: float = 0.0,
           progress: bool | None = None) -> tuple[list[dict], dict]:
    """Run (or resume) every (export, switching) pair; returns all episode records and the measured speeds.

    ``horizon`` shortens T_max (600 single / 1800 composite) for smoke runs only. ``env`` is
    ``testbed`` (videos are recorded) or ``minestudio`` (the real game; see ``minestudio_env``).
    """
    if env not in ENVIRONMENTS:
        raise ValueError(f"env: expected one of {list(ENVIRONMENTS)}, got {env!r}")
    if control not in CONTROLS or (control == "scripted" and env != "testbed"):
        raise ValueError(f"control: expected one of {list(CONTROLS)} ('scripted' on the testbed only), "
                         f"got {control!r} with env {env!r}")
    out = Path(out)
    progress = sys.stderr.isatty() if progress is None else progress
    if names and len(names) != len(exports):
        raise ValueError(f"names: {len(names)} names for {len(exports)} exports")
    task_sets = resolve_task_sets(tasks)
    calib = CalibrationFile.load(calibration) if calibration else None
    if "cd" in switching and calib is None:
        raise ValueError("switching 'cd' needs --calibration (the calibration.json written by --mode e1)")
    out.mkdir(parents=True, exist_ok=True)
    path, ref_path = out / EPISODES_FILE, out / REFERENCE_FILE
    finished, references = read_finished(path), read_finished(ref_path)
    done = {r["key"] for r in finished + references}
    held = ((path, finished), (ref_path, references))   # each results file with the records read from it
    for file, recs in held:
        other = sorted({r.get("control", "learned") for r in recs} - {control})
        if other:
            raise ValueError(f"{file}: holds episodes under {other[0]} control, this run is {control}; "
                             "use another --out")
    composites = [ts for ts in task_sets if len(ts) > 1]
    make_actor = None
    if control == "scripted":
        from prismatic_cab.sim.experts import make_expert

        def make_actor(spec, env):
            return make_expert(env.env, seed=spec.seed, noise=expert_noise)
    stats, requested = {}, set()
    for i, export in enumerate(exports):
        policy = EvalPolicy.load(export, names[i] if names else None)
        sha = policy.weights_sha256
        for file, recs in held:
            stale = sorted({r["key"].split("|")[0] for r in recs
                            if r["export"] == policy.name and r.get("export_sha256") != sha})
            if stale:
                raise ValueError(f"{file}: episodes of {stale[0]!r} were run with other weights than {export} "
                                 f"(sha256 {sha[:12]}...); use another --out to evaluate this export")
        method = policy.method_names((readout,))[0]
        try:
            rule = calib.rule_for(method, policy.head, policy.bpt_window, readout if policy.is_bpt else None) \
                if calib is not None and "cd" in switching else None
        except KeyError as err:  # no rule for this method: one clear line (exit code 2), not a traceback
            raise ValueError(err.args[0]) from None
        learnable = None
        if rule is not None and rule.kernel == "learnable":
            learnable = LearnableReadout.from_json(calib.entry(method).learnable, f"{calibration}: methods.{method}")
        for mode in switching:
            specs = plan_episodes(policy.name, mode, task_sets, episodes_per_task, seed)
            requested |= {s.key for s in specs}
            todo = [s for s in specs if s.key not in done]
            video_keys = {s.key for s in specs if int(s.key.rsplit("|", 1)[1]) < videos_per_task}

            def make_env(spec, video_keys=video_keys):
                made = _bare_env(env, spec, horizon)
                if env == "testbed" and spec.key in video_keys:
                    made.record_to(out / "videos", spec.key.replace("|", "_").replace(":", "-"))
                return made

            def on_done(result, env, mode=mode, policy=policy):
                env.close()
                record = _record(result, policy, mode, control)
                append_text(path, json.dumps(record) + "\n")
                finished.append(record)

            _, speed = run_episodes(policy, todo, make_env, switching=mode, rule=rule if mode == "cd" else None,
                                    stride=stride, greedy=greedy, seed=seed, batch_size=batch_size,
                                    learnable=learnable, on_done=on_done, make_actor=make_actor,
                                    stop_on_success=True, progress=progress)
            stats[f"{policy.name}|{mode}"] = speed
        if composites:  # the offline t* of each composite seed: switching OFF until sub-task 1 first succeeds
            specs = plan_episodes(policy.name, "reference", composites, episodes_per_task, seed)
            requested |= {s.key for s in specs}

            def on_reference(result, env, policy=policy):
                env.close()
                record = _record(result, policy, "off", control)
                append_text(ref_path, json.dumps(record) + "\n")
                references.append(record)

            _, speed = run_episodes(policy, [s for s in specs if s.key not in done],
                                    lambda spec: _bare_env(env, spec, horizon), switching="off", stride=stride,
                                    greedy=greedy, seed=seed, batch_size=batch_size, on_done=on_reference,
                                    make_actor=make_actor, stop_on_first_success=True, progress=progress)
            stats[f"{policy.name}|reference"] = speed
    # the folder may also hold episodes of other exports, modes or task sets from earlier runs: report only this one's
    return with_offline_t_star([r for r in finished if r["key"] in requested],
                               [r for r in references if r["key"] in requested]), stats


def _record(result, policy: EvalPolicy, mode: str, control: str) -> dict:
    return {"key": result.spec.key, "export": policy.name, "export_sha256": policy.weights_sha256,
            "switching": mode, "how_on": policy.how_on, "control": control,
            "tasks": list(result.spec.tasks), "seed": result.spec.seed,
            "first_success": result.first_success, "switch_step": result.switch_step,
            "success": result.success, "length": result.length}


def _bare_env(env: str, spec: EpisodeSpec, horizon: int | None):
    if env == "minestudio":
        from prismatic_cab.eval.minestudio_env import MineStudioEnv

        return MineStudioEnv(spec.tasks, max_steps=horizon)
    return TestbedEnv(spec.tasks, max_steps=horizon)


def with_offline_t_star(records: list[dict], references: list[dict]) -> list[dict]:
    """Copies of ``records``, each composite given ``t_star`` = its reference's first success of sub-task 1
    (same export, task tuple and seed); a composite without a reference is an error, not untimed."""
    t_star = {(r["export"], tuple(r["tasks"]), r["seed"]): r["first_success"][0] for r in references}
    out = []
    for r in records:
        r = dict(r)
        if len(r["tasks"]) > 1:
            key = (r["export"], tuple(r["tasks"]), r["seed"])
            if key not in t_star:
                raise ValueError(f"episode {r['key']}: no switching-OFF reference for {key} in {REFERENCE_FILE}")
            r["t_star"] = t_star[key]
        out.append(r)
    return out
