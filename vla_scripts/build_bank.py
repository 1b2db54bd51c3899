"""Build an E1 rollout bank: every task rolled out with switching OFF for T_max by a behaviour pool.

    python vla_scripts/build_bank.py --out runs/bank_dev --split dev --episodes_per_task 50 \
        [--tasks '[mine:oak_log, craft:crafting_table]'] [--behaviour '[expert:0.3, export:runs/cab/export]'] \
        [--workers 2] [--seed 0]

    # or make a folder of VPT recordings a bank (t* from each task's stat counter):
    python vla_scripts/build_bank.py --out /data/vpt_bank --split test --index_recordings true --tasks '[...]'

    # or seal a hand-written (or deliberately edited) bank.json as it stands:
    python vla_scripts/build_bank.py --out /data/my_bank --seal true

Seeds come from the split's own range (``prismatic_cab.sim.seeds``), disjoint from training data
and from the other split. Resumable; writes a sealed ``bank.json`` (each recording's size and
sha256, a digest of the episode list: a swapped recording or an edited field is refused when the
bank is read) and prints the event rate per task/group. The folder is locked while it is written.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.validation import require, require_choice
from prismatic_cab.util.cli import run_cli


@dataclass
class BuildBankConfig:
    out: str = ""
    split: str = "dev"                    # dev | test
    episodes_per_task: int = 10
    tasks: list[str] = field(default_factory=list)      # empty = every testbed single task
    behaviour: list[str] = field(default_factory=lambda: ["expert:0.0", "expert:0.3", "expert:0.6"])
    workers: int = 1
    seed: int = 0
    stride: int = 4                       # query stride of export behaviours
    batch_size: int = 8                   # export behaviours: episodes per policy call
    horizon: int = 0                      # 0 = T_max (600 single / 1800 composite); shorter for smoke runs only
    index_recordings: bool = False        # index the VPT recordings already in --out instead of rolling out
    seal: bool = False                    # seal the bank.json already in --out (hand-written or edited) as it stands

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "an output folder", self.out)
        require_choice(self.split, "split", ("dev", "test"))
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.workers >= 1, "workers", "an integer >= 1", self.workers)
        require(self.seed >= 0, "seed", "an integer >= 0", self.seed)
        require(not (self.seal and self.index_recordings), "seal", "false with --index_recordings true (indexing "
                "seals the bank it writes)", self.seal)


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(BuildBankConfig, argv)
    if cfg.seal:
        from prismatic_cab.eval.detection.bank_builder import seal_bank

        summary = seal_bank(cfg.out)
    elif cfg.index_recordings:
        from prismatic_cab.eval.detection.bank_builder import index_recordings

        require(bool(cfg.tasks), "tasks", "the tasks whose events to index", cfg.tasks)
        summary = index_recordings(cfg.out, cfg.split, cfg.tasks)
    else:
        from prismatic_cab.data.tasks import TASKS
        from prismatic_cab.eval.detection.bank_builder import build_bank

        tasks = cfg.tasks or sorted(t for t, task in TASKS.items() if task.single)
        summary = build_bank(cfg.out, cfg.split, tasks, cfg.episodes_per_task, cfg.behaviour, seed=cfg.seed,
                             workers=cfg.workers, stride=cfg.stride, batch_size=cfg.batch_size,
                             horizon=cfg.horizon or None)
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
