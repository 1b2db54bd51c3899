"""The evaluation entrypoint: E1 (detection on a rollout bank), E2 (closed loop) and the BPT audit.

    # E1 from exports: score dev + test banks, calibrate (theta, L) on dev only, evaluate test with CIs
    python vla_scripts/evaluate.py --mode e1 --dev_bank runs/bank_dev --test_bank runs/bank_test \
        --exports '[runs/cab/export, runs/binary/export]' --readouts '[full, before, after]' --out runs/e1
    # E1 from score files of any detector
    python vla_scripts/evaluate.py --mode e1 --dev_scores dev.jsonl --test_scores test.jsonl --out runs/e1
    # E2: closed loop, fixed schedule vs the calibrated wrapper
    python vla_scripts/evaluate.py --mode e2 --exports '[runs/cab/export]' --calibration runs/e1/calibration.json \
        --switching '[fs, cd]' --tasks composite --episodes_per_task 10 --out runs/e2
    # audit plots of one export on a bank
    python vla_scripts/evaluate.py --mode audit --export runs/cab/export --bank runs/bank_test \
        --calibration runs/e1/calibration.json --out runs/audit

Loads only exports (never training code). The last line printed is a JSON summary.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.eval.app.config import EvaluateConfig
from prismatic_cab.eval.app.entrypoint import run_evaluation
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    summary = run_evaluation(parse_cli(EvaluateConfig, argv))
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
