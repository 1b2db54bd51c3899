"""Record DAgger data: a trained policy acts in the testbed, the scripted expert labels every step.

    python vla_scripts/record_dagger.py --out runs/dagger --export runs/study/exports/cab_when \
        --tasks '[mine:oak_log, combat:cow]' --episodes_per_task 16 --seed 100 [--expert_share 0.5]

The folder holds VPT recordings whose frames are the policy's states and whose actions are the expert's labels
(``prismatic_cab.eval.closed_loop.dagger``); give it to ``build_shards.py`` beside the expert recordings (the
same flags as the training data) and train again. Resumable; prints the success rate of the rollouts and the
share of steps that executed the expert's label.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import RecordDaggerConfig
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(RecordDaggerConfig, argv)
    from prismatic_cab.eval.closed_loop.dagger import record_dagger

    summary = record_dagger(cfg.out, cfg.export, cfg.tasks, cfg.episodes_per_task, cfg.seed,
                            expert_share=cfg.expert_share, label_noise=cfg.label_noise, horizon=cfg.horizon or None,
                            stride=cfg.stride, batch_size=cfg.batch_size, greedy=cfg.greedy,
                            greedy_actions=cfg.greedy_actions, view=cfg.view, labels=cfg.labels,
                            progress=sys.stderr.isatty())
    print(json.dumps({k: summary[k] for k in ("success_rate", "executed_expert_share")}
                     | {"out": cfg.out, "episodes": len(summary["episodes"])}))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
