"""The study's stages: each runs the real entrypoints (as subprocesses, exactly what a user runs by hand) and
writes ``DIR/<stage>/.done`` (JSON: the commands, wall seconds, the stage's summary); a rerun skips it.

Why subprocesses and markers: every stage is then reproducible from the command recorded in its marker,
a stopped run continues at the first stage without a marker (trainings also resume per method), and this
module never imports torch, so a fully done study re-checks in well under a second per stage.
Logs of every command go to ``DIR/<stage>/logs/``; a failing command stops the study naming its log.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from prismatic_cab.study.presets import BPT_METHODS, E1_READOUTS, METHODS, StudyPreset

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "vla_scripts"
CONFIGS = ROOT / "configs" / "testbed"
PY = sys.executable
THREADS = ["--num_threads", "1"]   # evaluate.py on this 2-core box: one intra-op thread per process


class StageError(RuntimeError):
    pass


def _last_json(text: str, where: str) -> dict:
    lines = [ln for ln in text.strip().splitlines() if ln.strip().startswith("{")]
    if not lines:
        raise StageError(f"{where}: printed no JSON summary line")
    return json.loads(lines[-1])


def run_commands(stage: str, out: Path, named: list[tuple[str, list[str]]], parallel: int) -> dict[str, dict]:
    """Run ``(name, cmd)`` pairs, ``parallel`` at a time; each one's last JSON line by name."""
    logs = out / stage / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if parallel > 1:
        env["OMP_NUM_THREADS"] = "1"   # processes side by side: no thread oversubscription on 2 cores
    pending, running, results = list(named), [], {}
    while pending or running:
        while pending and len(running) < parallel:
            name, cmd = pending.pop(0)
            log = open(logs / f"{name.replace('/', '_')}.log", "w")
            print(f"   [{stage}] {name}: {' '.join(cmd)}", flush=True)
            running.append((name, cmd, log, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True,
                                                             env=env, cwd=ROOT)))
        name, cmd, log, proc = running.pop(0)
        stdout, _ = proc.communicate()
        log.write("\n--- stdout ---\n" + stdout)
        log.close()
        if proc.returncode != 0:
            for _, _, other_log, other in running:
                other.kill()
                other_log.close()
            raise StageError(f"stage {stage}: '{name}' failed with exit code {proc.returncode}; see {log.name}")
        results[name] = _last_json(stdout, f"stage {stage}: '{name}'")
    return results


def done_marker(out: Path, stage: str) -> Path:
    return out / stage / ".done"


def run_stage(out: Path, stage: str, body: Callable[[], tuple[list[list[str]], dict]]) -> dict:
    """Run ``body`` (returns its commands and summary) unless ``DIR/<stage>/.done`` exists; the marker."""
    marker = done_marker(out, stage)
    if marker.exists():
        record = json.loads(marker.read_text())
        print(f"== {stage}: done ({record['seconds']:.1f}s when run), skipped", flush=True)
        return {**record, "skipped": True}
    print(f"== {stage}", flush=True)
    start = time.perf_counter()
    commands, summary = body()
    record = {"stage": stage, "command": [" ".join(c) for c in commands],
              "seconds": round(time.perf_counter() - start, 2), "summary": summary}
    marker.parent.mkdir(parents=True, exist_ok=True)
    tmp = marker.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(marker)
    print(f"   {stage} done in {record['seconds']:.1f}s", flush=True)
    return {**record, "skipped": False}


def listing(items) -> str:
    return "[" + ", ".join(items) + "]"


# ------------------------------------------------------------------------------------------------- stages
def stage_data(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    rec, shards = out / "data" / "recordings", out / "data" / "shards"
    c1 = [PY, str(SCRIPTS / "make_demo_data.py"), "--out", str(rec), "--episodes_per_task",
          str(p.train_episodes_per_task), "--seed", str(p.data_seed), "--tasks", listing(p.tasks),
          "--workers", str(p.workers), "--noise", str(p.train_noise)]
    c2 = [PY, str(SCRIPTS / "build_shards.py"), "--input", str(rec), "--output", str(shards),
          "--workers", str(p.workers), "--overwrite", "true"]
    data = run_commands("data", out, [("recordings", c1)], 1)["recordings"]
    built = run_commands("data", out, [("shards", c2)], 1)["shards"]
    return [c1, c2], {"recordings": data, "shards": {k: built.get(k) for k in
                                                     ("events", "segments_per_split", "events_per_group")}}


def _train_cmd(out: Path, p: StudyPreset, method: str) -> list[str]:
    run_dir = out / "train" / method
    head = [PY, str(SCRIPTS / "train.py")] if p.train_nproc == 1 else \
        [PY, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={p.train_nproc}",
         str(SCRIPTS / "train.py")]
    resume = ["--resume", "true"] if (run_dir / "checkpoints" / "latest").exists() else ["--overwrite", "true"]
    return [*head, "--config_path", str(CONFIGS / f"{method}.yaml"), "--data_root", str(out / "data" / "shards"),
            "--run_dir", str(run_dir), "--max_steps", str(p.max_steps), "--global_batch_size",
            str(p.global_batch_size), "--per_device_batch_size", str(p.per_device_batch_size),
            "--save_interval", str(p.save_interval), "--log_interval", str(max(1, p.max_steps // 10)),
            "--data.num_workers", str(p.loader_workers), *resume]


def stage_train(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    todo = [(m, _train_cmd(out, p, m)) for m in METHODS if not (out / "train" / m / ".done").exists()]
    results = {}
    batch = run_commands("train", out, todo, p.parallel) if todo else {}
    for m, summary in batch.items():
        (out / "train" / m / ".done").write_text(json.dumps({"summary": summary}))
    for m in METHODS:
        summary = json.loads((out / "train" / m / ".done").read_text())["summary"]
        last = summary.get("last", {})
        results[m] = {"step": summary.get("step"), "loss": last.get("loss"), "samples_per_s": last.get("samples_per_s"),
                      "bpt_accuracy": last.get("bpt_accuracy"), "metrics": str(out / "train" / m / "metrics.jsonl")}
    return [c for _, c in todo], results


def stage_exports(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmds = [(m, [PY, str(SCRIPTS / "export.py"), "--checkpoint", str(out / "train" / m / "checkpoints" / "latest"),
                 "--out", str(out / "exports" / m)]) for m in METHODS]
    res = run_commands("exports", out, cmds, p.parallel)
    return [c for _, c in cmds], {m: {"step": r.get("step"), "num_parameters": r.get("num_parameters")}
                                  for m, r in res.items()}


def behaviours(out: Path, p: StudyPreset) -> list[str]:
    return [*p.bank_experts, *[f"export:{out / 'exports' / m}" for m in METHODS]]


def stage_banks(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    workers = max(1, p.workers // 2) if p.parallel > 1 else p.workers
    cmds = [(split, [PY, str(SCRIPTS / "build_bank.py"), "--out", str(out / "banks" / split), "--split", split,
                     "--episodes_per_task", str(p.bank_episodes_per_task), "--tasks", listing(p.tasks),
                     "--behaviour", listing(behaviours(out, p)), "--workers", str(workers), "--seed", "0",
                     "--horizon", str(p.bank_horizon)]) for split in ("dev", "test")]
    res = run_commands("banks", out, cmds, min(2, p.parallel))
    groups = sorted({t.split(":")[0] for t in p.tasks})
    summary = {split: {"episodes": r["episodes"],
                       "event_rate_per_group": {g: r["event_rates"][g] for g in groups if g in r["event_rates"]}}
               for split, r in res.items()}
    return [c for _, c in cmds], summary


def stage_e1(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "banks" / "dev"),
           "--test_bank", str(out / "banks" / "test"),
           "--exports", listing(str(out / "exports" / m) for m in METHODS), "--names", listing(METHODS),
           "--readouts", listing(E1_READOUTS), "--bootstrap", str(p.bootstrap), "--out", str(out / "e1"),
           "--recalibrate", "true", *THREADS]
    res = run_commands("e1", out, [("e1", cmd)], 1)["e1"]
    return [cmd], {"table": str(out / "e1" / "table.md"), "f1": res.get("methods"), "speed": res.get("speed")}


def write_control_scores(src: Path, dst: Path, seed: int) -> dict:
    """``src`` score lines plus ``control/constant`` and ``<method>/shuffled`` (scores permuted across episodes)."""
    rows = [json.loads(line) for line in src.read_text().splitlines() if line.strip()]
    by_method: dict[str, list[dict]] = {}
    for r in rows:
        by_method.setdefault(r["method"], []).append(r)
    out_rows = list(rows)
    first = next(iter(by_method.values()))
    out_rows += [{**r, "method": "control/constant", "scores": [1.0] * len(r["scores"])} for r in first]
    rng = random.Random(seed)
    for method, mrows in by_method.items():
        order = list(range(len(mrows)))
        rng.shuffle(order)
        for r, j in zip(mrows, order):
            donor = mrows[j]["scores"]
            n = len(r["scores"])
            scores = (donor + [donor[-1]] * n)[:n] if donor else [0.0] * n   # episodes may differ in length
            out_rows.append({**r, "method": f"{method}/shuffled", "scores": scores})
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text("".join(json.dumps(r) + "\n" for r in out_rows))
    return {"methods": len(by_method), "controls": len(by_method) + 1}


def stage_e1_controls(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    ctrl = out / "e1_controls"
    info = {split: write_control_scores(out / "e1" / f"scores_{split}.jsonl", ctrl / f"scores_{split}.jsonl",
                                        seed=1 if split == "dev" else 2) for split in ("dev", "test")}
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_scores", str(ctrl / "scores_dev.jsonl"),
           "--test_scores", str(ctrl / "scores_test.jsonl"), "--bootstrap", str(p.bootstrap),
           "--out", str(ctrl / "eval"), "--recalibrate", "true", *THREADS]
    run_commands("e1_controls", out, [("e1_controls", cmd)], 1)
    return [cmd], {"results": str(ctrl / "eval" / "results.json"), "score_files": info}


def stage_e2(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e2",
           "--exports", listing(str(out / "exports" / m) for m in BPT_METHODS), "--names", listing(BPT_METHODS),
           "--calibration", str(out / "e1" / "calibration.json"), "--switching", "[fs, cd]",
           "--tasks", listing(p.e2_composites), "--episodes_per_task", str(p.e2_episodes_per_task),
           "--videos_per_task", "0", "--bootstrap", str(p.bootstrap), "--horizon", str(p.e2_horizon),
           "--out", str(out / "e2"), *THREADS]
    res = run_commands("e2", out, [("e2", cmd)], 1)["e2"]
    return [cmd], {"table": str(out / "e2" / "table.md"), "episodes": res.get("episodes")}


def stage_audit(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "audit", "--export", str(out / "exports" / "cab"),
           "--names", "[cab]", "--bank", str(out / "banks" / "test"),
           "--calibration", str(out / "e1" / "calibration.json"), "--out", str(out / "audit"), *THREADS]
    res = run_commands("audit", out, [("audit", cmd)], 1)["audit"]
    return [cmd], {"plots": res.get("plots"), "reliability": str(out / "audit" / "reliability.png")}


#: in order; the stages of one inner tuple depend only on earlier ones and run side by side (one process each)
STAGE_GROUPS: tuple[tuple[tuple[str, Callable], ...], ...] = (
    (("data", stage_data),), (("train", stage_train),), (("exports", stage_exports),), (("banks", stage_banks),),
    (("e1", stage_e1),), (("e1_controls", stage_e1_controls), ("e2", stage_e2), ("audit", stage_audit)),
)
STAGES = tuple(s for group in STAGE_GROUPS for s in group)


def run_group(out: Path, p: StudyPreset, group: tuple[tuple[str, Callable], ...]) -> dict[str, dict]:
    """Run a group's stages concurrently (threads that wait on subprocesses); markers as ``run_stage``."""
    if len(group) == 1:
        name, body = group[0]
        return {name: run_stage(out, name, lambda: body(out, p))}
    with ThreadPoolExecutor(len(group)) as pool:
        futures = {name: pool.submit(run_stage, out, name, lambda body=body: body(out, p)) for name, body in group}
        return {name: f.result() for name, f in futures.items()}
