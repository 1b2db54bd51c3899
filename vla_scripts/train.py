"""Train a CaB policy (or a baseline) with FSDP2: ``torchrun`` for many ranks, plain ``python`` for one.

    torchrun --nproc_per_node 2 vla_scripts/train.py --config_path configs/cab_tiny.yaml \
        --data_root runs/demo/shards --run_dir runs/demo/train --max_steps 20 \
        --global_batch_size 8 --per_device_batch_size 2 --optimizer.type adamw

``--resume true`` continues from ``run_dir``'s latest complete checkpoint (also on another world
size); a resume that changes a training field must list it (``--resume_overrides '[max_steps]'``).
A used ``run_dir`` needs ``--resume true`` or ``--overwrite true``, and one run at a time holds it.
The last line printed (rank 0) is a JSON summary; a refusal is one ``error: ...`` line, exit code 2.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.strategy import FSDPStrategy
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(TrainConfig, argv)
    ctx = init_distributed(cfg.device, cfg.backend, cfg.replicate_degree)
    try:
        summary = FSDPStrategy(cfg, ctx).train()
    finally:
        ctx.teardown()
    if ctx.is_rank_zero:
        print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:], finalize=False)  # it starts a process group: see util.cli
