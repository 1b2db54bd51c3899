"""How the study runs a stage: its commands as subprocesses (the real entrypoints, exactly what a user runs by
hand), ``DIR/<stage>/.done`` (JSON: the commands, wall seconds, the stage's summary) and a rerun skipping it.

Why subprocesses and markers: every stage is then reproducible from the command recorded in its marker,
a stopped run continues at the first stage without a marker (trainings also resume per method), and this
package never imports torch, so a fully done study re-checks in well under a second per stage.
Logs of every command go to ``DIR/<stage>/logs/``; a failing command stops the study naming its log.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from prismatic_cab.util.io import atomic_write_text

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


def run_commands(stage: str, out: Path, named: list[tuple[str, list[str]]], parallel: int,
                 on_done: Callable[[str, dict], None] | None = None) -> dict[str, dict]:
    """Run ``(name, cmd)`` pairs, ``parallel`` at a time; each one's last JSON line (+ its wall seconds) by name.

    ``on_done(name, result)`` runs as soon as a command succeeds (a training marks itself done at once,
    so a study stopped mid-stage does not redo it). A failure kills the others and names its log.
    """
    logs = out / stage / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if parallel > 1:
        env["OMP_NUM_THREADS"] = "1"   # processes side by side: no thread oversubscription on 2 cores
    pending, running, results = list(named), [], {}
    while pending or running:
        while pending and len(running) < parallel:
            name, cmd = pending.pop(0)
            stem = logs / name.replace("/", "_")
            log, stdout = open(f"{stem}.log", "w"), open(f"{stem}.stdout", "w+")
            print(f"   [{stage}] {name}: {' '.join(cmd)}", flush=True)
            running.append((name, log, stdout, time.perf_counter(),
                            subprocess.Popen(cmd, stdout=stdout, stderr=log, text=True, env=env, cwd=ROOT)))
        finished = [r for r in running if r[4].poll() is not None]
        if not finished:
            time.sleep(0.2)
            continue
        for item in finished:
            running.remove(item)
            name, log, stdout, started, proc = item
            seconds = round(time.perf_counter() - started, 1)
            log.close()
            stdout.seek(0)
            text = stdout.read()
            stdout.close()
            if proc.returncode != 0:
                for _, other_log, other_out, _, other in running:
                    other.kill()
                    other_log.close()
                    other_out.close()
                raise StageError(f"stage {stage}: '{name}' failed with exit code {proc.returncode}; see {log.name}")
            results[name] = {**_last_json(text, f"stage {stage}: '{name}'"), "wall_seconds": seconds}
            if on_done is not None:
                on_done(name, results[name])
    return results


def done_marker(out: Path, stage: str) -> Path:
    return out / stage / ".done"


def utc_now() -> str:
    """The current UTC time as the markers write it (ISO 8601, seconds, Z)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


@dataclass(frozen=True)
class StageRecord:
    """A stage's done-marker ``DIR/<stage>/.done``: its commands, UTC start and finish, seconds and summary.

    ``skipped`` is not in the marker: it says whether this invocation found the marker (True) or ran the
    stage (False); None for a record read from a marker alone."""

    stage: str
    command: list[str]
    started_at: str | None
    finished_at: str | None
    seconds: float
    summary: dict
    skipped: bool | None = None

    def to_json(self) -> dict:
        """The marker's content (no ``skipped``)."""
        return {"stage": self.stage, "command": self.command, "started_at": self.started_at,
                "finished_at": self.finished_at, "seconds": self.seconds, "summary": self.summary}

    def as_run(self) -> dict:
        """The marker plus ``skipped``: what ``run_stage`` returns to the CLI."""
        return {**self.to_json(), "skipped": self.skipped}

    @classmethod
    def from_json(cls, d: object, where: str) -> StageRecord:
        """A marker (or ``as_run``'s dict); markers of older studies may lack the start and finish times."""
        missing = [k for k in ("stage", "command", "seconds", "summary") if not isinstance(d, dict) or k not in d]
        if missing:
            raise StageError(f"{where}: missing field {missing[0]!r} (a stage marker has stage, command, "
                             f"started_at, finished_at, seconds and summary)")
        return cls(d["stage"], d["command"], d.get("started_at"), d.get("finished_at"), d["seconds"], d["summary"],
                   d.get("skipped"))


def run_stage(out: Path, stage: str, body: Callable[[], tuple[list[list[str]], dict]]) -> dict:
    """Run ``body`` (returns its commands and summary) unless ``DIR/<stage>/.done`` exists; the marker
    (``StageRecord.as_run``)."""
    marker = done_marker(out, stage)
    if marker.exists():
        record = replace(StageRecord.from_json(json.loads(marker.read_text()), str(marker)), skipped=True)
        print(f"== {stage}: done ({record.seconds:.1f}s when run), skipped", flush=True)
        return record.as_run()
    print(f"== {stage}", flush=True)
    start, started_at = time.perf_counter(), utc_now()
    commands, summary = body()
    record = StageRecord(stage, [" ".join(c) for c in commands], started_at, utc_now(),
                         round(time.perf_counter() - start, 2), summary, skipped=False)
    atomic_write_text(marker, json.dumps(record.to_json(), indent=1))
    print(f"   {stage} done in {record.seconds:.1f}s", flush=True)
    return record.as_run()


def listing(items) -> str:
    return "[" + ", ".join(items) + "]"


