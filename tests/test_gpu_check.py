"""``vla_scripts/gpu_check.py`` on CPU: the GPU parts are skipped with a reason, and each check's code runs on CPU.

No GPU reaches this repository's CI, so the script must at least be importable, configurable and
correct in the parts a CPU can run (the training-step harness, the FLOP count, the collectives
worker on gloo) on the day it is pointed at a GPU.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from prismatic_cab.models import get_policy

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "vla_scripts"))
import gpu_check  # noqa: E402


def test_on_cpu_the_gpu_parts_are_skipped_and_say_why(tmp_path):
    out = tmp_path / "gpu_check.json"
    env = {**os.environ, "CUDA_VISIBLE_DEVICES": "", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "gpu_check.py"), "--out", str(out)],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report == json.loads(out.read_text())
    assert report["ran_on_gpu"] is False and report["status"] == "skipped"
    assert set(report["sections"]) == {"nccl", "precision", "memory_3b"}
    for section in report["sections"].values():
        assert section["status"] == "skipped" and "no CUDA device" in section["reason"]


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="sections"):
        gpu_check.GpuCheckConfig(sections=["nccl", "mfu"])
    with pytest.raises(ValueError, match="precision_sizes"):
        gpu_check.GpuCheckConfig(precision_sizes=["huge"])


def test_collectives_check_runs_on_gloo():
    result = gpu_check.check_collectives(2, "gloo", 1)
    assert result["status"] == "ok" and result["world_size"] == 2 and result["all_reduce_s"] > 0


@pytest.fixture(scope="module")
def one_rank_mesh():
    from prismatic_cab.training.distributed import init_distributed

    ctx = init_distributed("cpu", "gloo")
    yield ctx.mesh
    ctx.teardown()


def test_precision_and_memory_checks_run_on_cpu(one_rank_mesh):
    cpu = torch.device("cpu")
    precision = gpu_check.check_precision("tiny", one_rank_mesh, cpu, steps=2, batch_size=2, rtol=0.05)
    assert precision["bf16_precision_used"] == "bf16" and len(precision["loss_fp32"]) == 2
    assert precision["status"] == "ok", precision  # bf16 CPU kernels agree with fp32 at the first steps
    cfg = gpu_check.train_config(*gpu_check.SIZES["tiny"])
    case = gpu_check.check_memory_case(cfg, get_policy(cfg.model, device="meta"), one_rank_mesh, cpu, batch_size=2,
                                       checkpointing=True, steps=1, tolerance=0.1)
    assert case["status"] == "skipped" and "peak-memory counter" in case["reason"]
    assert case["tokens_per_s"] > 0 and case["mfu"] is None and case["plan_bytes"] > 0


def test_flop_count_includes_the_frozen_vision_tower():
    cfg = gpu_check.train_config(str(ROOT / "configs" / "cab_paligemma_3b.yaml"))
    policy = get_policy(cfg.model, device="meta")
    from prismatic_cab.data.synthetic import synthetic_batch
    from prismatic_cab.models.text import ByteTokenizer

    batch = synthetic_batch(gpu_check.train_config(*gpu_check.SIZES["tiny"]).model, ByteTokenizer(), 1)
    flops = gpu_check.training_flops_per_sample(policy, batch)
    tokens = gpu_check.sequence_length(policy, batch)
    decoder_only = 6 * sum(p.numel() for p in policy.decoder.layers.parameters()) * tokens
    siglip = 2 * sum(p.numel() for p in policy.vision_tower.parameters()) * 256 * 4
    assert tokens == 4 * 256 + batch.text_ids.shape[1] + policy.layout(batch.chunk_len).length
    assert flops > decoder_only + siglip
