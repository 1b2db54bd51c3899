"""Export a training checkpoint's trainable modules for evaluation (offline, CPU, no process group).

    python vla_scripts/export.py --checkpoint runs/demo/train/checkpoints/latest --out runs/demo/export

``--checkpoint`` may be an fsspec URL (a run dir on ``s3://``/``gs://``); ``--out`` is a local folder.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import ExportConfig
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    cfg = parse_cli(ExportConfig, argv)
    manifest = export_checkpoint(cfg.checkpoint, cfg.out)
    summary = {"out": cfg.out, "step": manifest["step"], "num_parameters": manifest["num_parameters"],
               "sha256": manifest["sha256"]}
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
