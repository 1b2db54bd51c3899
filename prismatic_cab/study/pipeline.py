"""The study as a graph of stages: which stage needs which, how many cores it keeps busy, and a scheduler.

Why a graph and not a list: most evaluation stages run one single-threaded process, so on a 2-core box a
list would leave a core idle for half the study. Every stage names the stages it reads from and its
core weight (2 = a 2-rank training or a 2-worker bank build, 1 = one ``evaluate.py --num_threads 1``);
the scheduler starts ready stages in table order while their weights fit ``cores`` (a stage heavier than
the budget still runs when nothing else does). Markers (``runner.run_stage``) make every stage
resumable, so the order only affects wall time, never results.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.study import ablations, stages
from prismatic_cab.study.presets import StudyPreset
from prismatic_cab.study.runner import ROOT, StageError, run_stage  # noqa: F401  (ROOT, StageError: the CLI's)


@dataclass(frozen=True)
class Stage:
    name: str
    body: Callable[[Path, StudyPreset], tuple[list[list[str]], dict]]
    needs: tuple[str, ...]
    cores: int
    ablation: bool = False     # only in a preset with ablation rows


STAGES: tuple[Stage, ...] = (
    Stage("data", stages.stage_data, (), 2),
    Stage("select", stages.stage_select, ("data",), 2),
    Stage("train", stages.stage_train, ("select",), 2),
    Stage("exports", stages.stage_exports, ("train",), 1),
    Stage("banks", stages.stage_banks, ("exports",), 2),
    Stage("e2_single", stages.stage_e2_single, ("exports",), 1),
    Stage("e1", stages.stage_e1, ("banks",), 1),
    Stage("e1_position0", stages.stage_e1_position0, ("banks",), 1),
    Stage("e1_controls", stages.stage_e1_controls, ("e1",), 1),
    Stage("e2", stages.stage_e2, ("e1",), 1),
    Stage("audit", stages.stage_audit, ("e1",), 1),
    Stage("e2_scripted", stages.stage_e2_scripted, ("e1",), 1),
    Stage("ablation_train", ablations.stage_ablation_train, ("select",), 2, True),
    Stage("ablation_exports", ablations.stage_ablation_exports, ("ablation_train",), 1, True),
    Stage("ablation_e1", ablations.stage_ablation_e1, ("ablation_exports", "e1"), 2, True),
    Stage("ablation_e2", ablations.stage_ablation_e2, ("ablation_e1",), 2, True),
)


def stages_for(p: StudyPreset) -> tuple[Stage, ...]:
    return tuple(s for s in STAGES if p.ablations or not s.ablation)


def run_all(out: Path, p: StudyPreset, cores: int = 2) -> dict[str, dict]:
    """Run every stage of ``p`` once its needs are done; each stage's marker record by name (table order)."""
    todo = list(stages_for(p))
    records: dict[str, dict] = {}
    running: dict[str, threading.Thread] = {}
    failures: list[BaseException] = []
    lock = threading.Condition()

    def work(stage: Stage) -> None:
        try:
            record = run_stage(out, stage.name, lambda: stage.body(out, p))
        except BaseException as err:   # re-raised in the caller's thread
            record = None
            failures.append(err)
        with lock:
            if record is not None:
                records[stage.name] = record
            running.pop(stage.name)
            lock.notify_all()

    with lock:
        while todo or running:
            if failures and not running:
                raise failures[0]
            busy = sum(s.cores for s in STAGES if s.name in running)
            for stage in [s for s in todo if not failures]:
                ready = all(n in records for n in stage.needs)
                if ready and (not running or busy + stage.cores <= cores):
                    todo.remove(stage)
                    running[stage.name] = threading.Thread(target=work, args=(stage,), daemon=True)
                    running[stage.name].start()
                    busy += stage.cores
            if failures and not running:
                raise failures[0]
            if not running and todo:
                raise StageError(f"stages {[s.name for s in todo]} wait on stages that never ran")
            lock.wait()
    return {s.name: records[s.name] for s in stages_for(p)}
