"""Build a policy on the ``meta`` device (no weights, no network) and print its accounting as JSON.

    python vla_scripts/inspect_model.py --config_path configs/cab_paligemma_3b.yaml

The last line printed is one JSON object: params (total/trainable/frozen/by_module), vocab sizes,
the sequence token counts and the per-rank memory plan for ``--optimizer.type`` on ``--world_size``
ranks (optimizer state as our implementations allocate it).
"""

from __future__ import annotations

import json
import sys
from typing import Sequence

from prismatic_cab.conf import parse_cli
from prismatic_cab.conf.scripts import InspectConfig
from prismatic_cab.models import get_policy
from prismatic_cab.models.accounting import parameter_counts, sequence_counts
from prismatic_cab.training.memory_plan import memory_plan
from prismatic_cab.util.cli import run_cli


def inspect(cfg: InspectConfig) -> dict[str, object]:
    policy = get_policy(cfg.model, device="meta")
    vocab = {
        "bpt": policy.completion_head.vocab.size if policy.is_bpt else 0,
        "button": policy.action_tokenizer.num_buttons,
        "mouse": policy.action_tokenizer.num_mouse,
        "text": policy.vlm.config.text_config.vocab_size,
    }
    return {
        "backbone": cfg.model.backbone.backbone_id,
        "completion": cfg.model.completion.head_id,
        "params": parameter_counts(policy),
        "vocab": vocab,
        "sequence": sequence_counts(policy),
        "memory": memory_plan(policy, cfg.optimizer, cfg.world_size, cfg.per_device_batch_size,
                              "fp32" if cfg.precision == "fp32" else "bf16", cfg.activation_checkpointing),
    }


def main(argv: Sequence[str]) -> dict[str, object]:
    cfg = parse_cli(InspectConfig, argv)
    report = inspect(cfg)
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
