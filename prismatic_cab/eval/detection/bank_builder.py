"""``build_bank``: roll out a behaviour pool with switching OFF for T_max steps per episode and record a bank.

Per task, episode i gets the seed ``episode_seed(split, seed, i)`` (the split's own range, disjoint
from training data and from the other split) and a behaviour dealt from the pool (``deal_behaviours``:
an equal mixture by construction, every entry playing the same share of the episodes to one, where an
independent draw per episode left the published banks at 30 expert and 18 policy episodes of 48), so a
bank is a pure function of its settings. Pool entries:

- ``expert:EPS`` -- the testbed's scripted expert with behaviour noise EPS (``make_expert(...,
  noise=EPS)``), the knob that makes failures (no-event episodes) occur;
- ``export:PATH`` -- a trained policy (the paper's equal mixture over the trained methods), run in
  closed loop by ``rollout`` with the same schedule as E2, batched.

Every episode runs the full horizon (600 single / 1800 composite) and is written as a VPT
recording plus a sidecar ``<recording>.episode.json`` once complete; a rerun skips episodes whose
sidecar exists (resumable), refuses other settings than the ones the folder was started with
(``bank_settings.json``), and writes ``bank.json`` from the sidecars at the end, sealed (the size
and sha256 of every recording file and a digest of the episode list; ``bank.py``).
``index_recordings`` seals the banks it indexes, and ``seal_bank`` seals a hand-written (or
deliberately edited) ``bank.json``.

The output folder is held while it is written (``util/folder_lock.hold_output_folder``): a second
build into it is refused naming the holder's host and pid. A full disk stops the build with one
line naming the folder and its free space; the recordings of unfinished episodes are dropped
without failing a second time and without leaving ``.tmp`` files, and a rerun resumes.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
import zlib
from pathlib import Path

import numpy as np
from tqdm import tqdm

from prismatic_cab.data.tasks import get_task
from prismatic_cab.eval.closed_loop.envs import TestbedEnv, instruction_of
from prismatic_cab.eval.closed_loop.recorded import check_settings, record_policy_episodes, sidecar
from prismatic_cab.eval.detection.bank import BANK_FILE, SEAL_FIELD, Bank, BankError, read_bank_json, sealed_bank_json
from prismatic_cab.sim.seeds import episode_seed
from prismatic_cab.util.folder_lock import hold_output_folder
from prismatic_cab.util.io import atomic_write_json, disk_full, is_disk_full

SETTINGS_FILE = "bank_settings.json"
LOW_NO_EVENT_RATE = 0.10


def parse_behaviour(entry: str) -> tuple[str, str]:
    """``expert:EPS`` or ``export:PATH`` -> (kind, argument), with a clear error otherwise."""
    kind, _, arg = str(entry).partition(":")
    if kind == "expert":
        try:
            eps = float(arg)
        except ValueError:
            eps = -1.0
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"behaviour {entry!r}: expected expert:EPS with EPS in [0, 1]")
        return kind, arg
    if kind == "export":
        if not (Path(arg) / "model.safetensors").is_file():
            raise ValueError(f"behaviour {entry!r}: {arg} is not an export folder (no model.safetensors)")
        return kind, arg
    raise ValueError(f"behaviour {entry!r}: expected 'expert:EPS' or 'export:PATH'")


#: how ``plan_bank`` assigns behaviours, kept in ``bank_settings.json``: a folder started under another rule is
#: refused on resume instead of mixing two assignments in one bank
BEHAVIOUR_DEAL = "round_robin_v1"


def deal_behaviours(n_tasks: int, episodes_per_task: int, behaviours: list[str], seed: int) -> list[list[str]]:
    """Per task, its episodes' behaviours: the pool in one order shuffled by ``seed``, dealt round-robin over the
    bank's episodes task after task. Every entry then plays floor or ceil of N / P of the N episodes, and of each
    task's n episodes floor or ceil of n / P (the equal mixture the paper's banks are, exact at every size)."""
    order = np.random.default_rng([seed, zlib.crc32(b"behaviour deal")]).permutation(len(behaviours))
    return [[behaviours[order[(k * episodes_per_task + i) % len(behaviours)]] for i in range(episodes_per_task)]
            for k in range(n_tasks)]


def plan_bank(split: str, tasks: list[str], episodes_per_task: int, behaviours: list[str], seed: int) -> list[dict]:
    """The bank's episodes (recording name, task, seed, behaviour) in a fixed order."""
    if split not in ("dev", "test"):
        raise ValueError(f"split: expected 'dev' or 'test', got {split!r}")
    if not behaviours:
        raise ValueError("behaviour: the pool is empty (give e.g. '[expert:0.2, export:runs/x/export]')")
    for b in behaviours:
        parse_behaviour(b)
    plan = []
    dealt = deal_behaviours(len(tasks), episodes_per_task, behaviours, seed)
    for task, played in zip(tasks, dealt):
        get_task(task)
        group, target = task.split(":")
        for i, behaviour in enumerate(played):
            run = f"-s{seed}" if seed else ""   # banks of one split with other base seeds never share a name
            plan.append({"recording": f"{split}/{group}-{target}{run}-{i:04d}", "task": task,
                         "seed": episode_seed(split, seed, i), "behaviour": behaviour})
    return plan


def _episode_record(job: dict, first_success: list, length: int) -> dict:
    return {**job, "instruction": instruction_of(job["task"]), "t_star": first_success[0], "length": length}


def _expert_job(args) -> dict:
    out, job, horizon = args
    from prismatic_cab.sim.experts import make_expert

    env = TestbedEnv((job["task"],), max_steps=horizon)
    env.record_to(out, job["recording"])
    env.reset(job["seed"])
    expert = make_expert(env.env, seed=job["seed"], noise=float(job["behaviour"].split(":", 1)[1]))
    try:
        for _ in range(env.max_steps):
            env.step(expert())
        env.close()
    except BaseException:
        from prismatic_cab.eval.closed_loop.rollout import drop_unpublished_recordings  # torch: only where it is needed

        drop_unpublished_recordings([env])   # never fails again (a full disk fails the writer's abort too)
        raise
    record = _episode_record(job, env.first_success, env.max_steps)
    atomic_write_json(sidecar(Path(out), job["recording"]), record)
    return record


def _export_jobs(out: Path, export: str, jobs: list[dict], stride: int, batch_size: int, horizon: int | None,
                 progress: bool) -> None:
    from prismatic_cab.eval.exported.policy import EvalPolicy

    record_policy_episodes(out, EvalPolicy.load(export), jobs, horizon,
                           lambda job, result: _episode_record(job, result.first_success, result.length),
                           switching="off", stride=stride, batch_size=batch_size,
                           seed=jobs[0]["seed"] if jobs else 0, progress=progress)


def build_bank(out: str | Path, split: str, tasks: list[str], episodes_per_task: int, behaviours: list[str],
               seed: int = 0, workers: int = 1, stride: int = 4, batch_size: int = 8, horizon: int | None = None,
               progress: bool | None = None) -> dict:
    """Build (or resume) a bank in ``out``; returns its summary (event rates per task and group).

    ``horizon`` shortens T_max (600) for smoke runs only; the paper's banks use the full horizon.
    """
    out = Path(out)
    progress = sys.stderr.isatty() if progress is None else progress
    settings = {"split": split, "tasks": list(tasks), "episodes_per_task": episodes_per_task,
                "behaviour": list(behaviours), "behaviour_deal": BEHAVIOUR_DEAL, "seed": seed, "stride": stride,
                "horizon": horizon}
    plan = plan_bank(split, tasks, episodes_per_task, behaviours, seed)
    out.mkdir(parents=True, exist_ok=True)
    with hold_output_folder(out):
        check_settings(out / SETTINGS_FILE, settings, "bank")
        try:
            episodes = _build(out, plan, settings, split, workers, stride, batch_size, horizon, progress)
        except OSError as err:
            if not is_disk_full(err):
                raise
            raise disk_full(err.filename or out / "(a recording)", folder=out) from None
    bank = Bank.load(out)
    rates = bank.event_rates()
    for group in sorted({e.group for e in bank.episodes}):
        no_event = 1.0 - rates[group]["event_rate"]
        if no_event < LOW_NO_EVENT_RATE:
            print(f"warning: bank {out}: group {group} has {no_event:.0%} no-event episodes (< "
                  f"{LOW_NO_EVENT_RATE:.0%}): False Completion rests on few episodes; raise the experts' noise "
                  "or add weaker behaviours", file=sys.stderr)
    return {"out": str(out), "split": split, "episodes": len(episodes), "event_rates": rates}


def _build(out: Path, plan: list[dict], settings: dict, split: str, workers: int, stride: int, batch_size: int,
           horizon: int | None, progress: bool) -> list[dict]:
    """Roll out the plan's missing episodes and write the sealed ``bank.json`` (the folder is held)."""
    atomic_write_json(out / SETTINGS_FILE, settings)
    todo = [j for j in plan if not sidecar(out, j["recording"]).is_file()]
    experts = [(str(out), j, horizon) for j in todo if j["behaviour"].startswith("expert:")]
    if experts:
        if workers > 1:
            with mp.get_context("spawn").Pool(workers) as pool:
                list(tqdm(pool.imap_unordered(_expert_job, experts), total=len(experts), desc=f"bank {split} experts",
                          disable=not progress))
        else:
            for job in tqdm(experts, desc=f"bank {split} experts", disable=not progress):
                _expert_job(job)
    for export in sorted({j["behaviour"] for j in todo if j["behaviour"].startswith("export:")}):
        jobs = [j for j in todo if j["behaviour"] == export]
        _export_jobs(out, export.split(":", 1)[1], jobs, stride, batch_size, horizon, progress)
    episodes = [json.loads(sidecar(out, j["recording"]).read_text()) for j in plan]
    atomic_write_json(out / BANK_FILE, sealed_bank_json(out, split, episodes, settings=settings))
    return episodes


def index_recordings(root: str | Path, split: str, tasks: list[str]) -> dict:
    """Make a folder of VPT recordings (e.g. real contractor data) a bank: t* from each task's stat counter.

    Every recording is one episode of the one task in ``tasks`` (a recording is a bank episode's
    id, so it cannot be listed once per task: index one folder per task), with switching OFF by
    construction (they are fixed trajectories); its first success is the first line whose stat
    exceeds its value on the first line, as the shard builder finds events.
    """
    from prismatic_cab.data.events import CounterTrack
    from prismatic_cab.data.shards.scan import find_recordings
    from prismatic_cab.data.vpt import read_jsonl
    from prismatic_cab.data.vpt.jsonl import stat_series

    if len(tasks) != 1:
        raise ValueError(f"tasks: index_recordings takes exactly one task (a recording is one bank episode), "
                         f"got {list(tasks)}; index one folder per task")
    root, [task] = Path(root), tasks
    with hold_output_folder(root):
        episodes = []
        for recording in find_recordings(root):
            lines = read_jsonl(root / f"{recording}.jsonl")
            series = stat_series(lines, get_task(task).stat_key, root / f"{recording}.jsonl")
            t_star = CounterTrack.from_series(series).first_above(int(series[0]))  # the shard builder's event rule
            episodes.append({"recording": recording, "task": task, "instruction": instruction_of(task),
                             "seed": None, "behaviour": "recording", "t_star": t_star, "length": len(lines)})
        atomic_write_json(root / BANK_FILE, sealed_bank_json(root, split, episodes))
    return {"out": str(root), "episodes": len(episodes)}


def seal_bank(root: str | Path) -> dict:
    """Seal the ``bank.json`` in ``root`` as it stands (hand-written, or deliberately edited after sealing).

    Every field is checked as ``Bank.load`` checks it; the seal (each recording's size and sha256, the
    episode list's digest) is recomputed from the files now in the folder."""
    root = Path(root)
    path = root / BANK_FILE
    with hold_output_folder(root):
        data = read_bank_json(root)
        if isinstance(data, dict) and "split" not in data:
            raise BankError(f"{path}: missing field 'split' (dev or test)")
        if isinstance(data, dict) and isinstance(data.get("episodes"), list):
            data = {k: v for k, v in data.items() if k != SEAL_FIELD}
            data["episodes"] = [{k: v for k, v in e.items() if k != "files"} if isinstance(e, dict) else e
                                for e in data["episodes"]]
        Bank.from_json(root, data)   # every field checked before anything is written
        extra = {k: v for k, v in data.items() if k not in ("split", "episodes")}
        atomic_write_json(path, sealed_bank_json(root, data["split"], data["episodes"], **extra))
    return {"out": str(root), "episodes": len(data["episodes"]), "sealed": True}


