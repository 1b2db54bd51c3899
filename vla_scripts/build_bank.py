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

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import BuildBankConfig
from prismatic_cab.conf.validation import require
from prismatic_cab.util.cli import run_cli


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
