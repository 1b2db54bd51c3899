"""The loop with host syncs only on log/save/last steps: metrics match an every-step-sync run at the sync steps,
and a non-finite step between two sync steps is still caught before the next update and any save."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_hardening_training import NaNLossAtStep2  # one poisoned-loss strategy for both suites

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.nonfinite import NonFiniteError
from prismatic_cab.training.strategy import FSDPStrategy

ROOT = Path(__file__).parents[1]


def run(shards, run_dir, strategy=FSDPStrategy, **overrides):
    args = {"config_path": str(ROOT / "configs" / "cab_tiny.yaml"), "data_root": str(shards), "run_dir": str(run_dir),
            "max_steps": 4, "global_batch_size": 2, "per_device_batch_size": 2, "save_interval": 0,
            "data.num_workers": 0, "optimizer.lr": 1e-3, "optimizer.warmup_ratio": 0.0, **overrides}
    cfg = parse_cli(TrainConfig, [x for k, v in args.items() for x in (f"--{k}", str(v))])
    ctx = init_distributed(cfg.device, cfg.backend)
    try:
        return strategy(cfg, ctx).train()
    finally:
        ctx.teardown()


def rows(run_dir):
    return [json.loads(line) for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def test_sync_steps_only_report_the_same_metrics(demo_shards, tmp_path):
    run(demo_shards, tmp_path / "every")
    run(demo_shards, tmp_path / "sparse", log_interval=3)
    every, sparse = {r["step"]: r for r in rows(tmp_path / "every")}, rows(tmp_path / "sparse")
    assert [r["step"] for r in sparse] == [3, 4]  # log step 3 and the last step
    for r in sparse:
        assert r["loss"] == every[r["step"]]["loss"] and r["grad_norm"] == every[r["step"]]["grad_norm"]
    assert sparse[-1]["tokens_seen"] == every[4]["tokens_seen"]


def test_a_non_finite_step_between_sync_steps_is_caught_at_the_next_one(demo_shards, tmp_path):
    with pytest.raises(NonFiniteError, match=r"step 2: non-finite loss or gradient norm, found at sync step 3"):
        run(demo_shards, tmp_path / "run", strategy=NaNLossAtStep2, log_interval=3)
    assert not (tmp_path / "run" / "checkpoints" / "latest").exists()
