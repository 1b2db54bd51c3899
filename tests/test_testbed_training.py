"""Training switches for the testbed study (issue 11): trained vision tower, per-position BPT metrics,
scheduled sampling, t* jitter.

Why: each switch changes what is trained or logged, so each has a test that its default is today's
behaviour exactly and that the switch does what it says (tiny model, one rank, a few seconds each).
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from conftest import make_batch, tiny_config

from prismatic_cab.conf import parse_cli
from prismatic_cab.conf.training import AdamWConfig, TrainConfig
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.models import get_policy
from prismatic_cab.models.accounting import parameter_counts
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.memory_plan import memory_plan
from prismatic_cab.training.strategy import FSDPStrategy, bpt_position_metrics
from test_training import base_args


def in_process(shards, run_dir, **overrides):
    """One FSDP rank in this process; returns the strategy after training."""
    cfg = parse_cli(TrainConfig, base_args(shards, run_dir, **overrides))
    ctx = init_distributed(cfg.device, cfg.backend, cfg.replicate_degree)
    try:
        strategy = FSDPStrategy(cfg, ctx)
        strategy.train()
        return strategy
    finally:
        ctx.teardown()


# --- model.freeze_vision -------------------------------------------------------------------------
def test_trained_vision_tower_gets_gradients_and_frozen_one_has_no_graph():
    trained = get_policy(tiny_config("how-on", freeze_vision=False))
    batch = make_batch(trained.cfg)
    trained.loss(trained(batch), batch).mean().backward()
    vision = list(trained.vision_tower.parameters())
    assert vision and all(p.requires_grad and p.grad is not None for p in vision)
    assert any(p.grad.abs().sum() > 0 for p in vision)
    assert not trained.decoder.embed_tokens.weight.requires_grad  # the text embedding stays frozen

    frozen = get_policy(tiny_config("how-on"))
    prefix, _ = frozen.embed_prefix(batch.frames, batch.text_ids, batch.text_mask)
    assert all(not p.requires_grad for p in frozen.vision_tower.parameters())
    out = frozen.vision_tower(pixel_values=torch.zeros(1, 3, 224, 224)).last_hidden_state
    assert out.grad_fn is None  # no parameter of the tower can carry a graph
    prefix_t, _ = trained.embed_prefix(batch.frames, batch.text_ids, batch.text_mask)
    assert prefix_t.grad_fn is not None


def test_trained_vision_tower_is_counted_by_the_memory_plan():
    frozen, trained = (get_policy(tiny_config("how-on", freeze_vision=f), device="meta") for f in (True, False))
    vision = parameter_counts(frozen)["by_module"]["vision_tower"]
    assert parameter_counts(trained)["trainable"] == parameter_counts(frozen)["trainable"] + vision
    a, b = (memory_plan(p, AdamWConfig(), world_size=1, precision="fp32")["per_rank"] for p in (frozen, trained))
    assert b["grads"] == a["grads"] + 4 * vision
    assert b["optimizer_state"] > a["optimizer_state"] and b["activations"] > a["activations"]


@pytest.fixture(scope="module")
def vision_run(demo_shards, tmp_path_factory):
    """2 steps of cab_tiny (How-ON) with a trained vision tower, one FSDP rank."""
    run_dir = tmp_path_factory.mktemp("vision_run") / "run"
    return in_process(demo_shards, run_dir, max_steps=2, **{"model.freeze_vision": "false"}), run_dir


def test_trained_vision_tower_trains_under_fsdp_and_exports_bit_exact(vision_run, tmp_path):
    init = get_policy(tiny_config("how-on", freeze_vision=False))
    strategy, run_dir = vision_run
    batch = strategy.loader.collate([strategy.loader.dataset[i] for i in (0, 3, 7)])
    with torch.no_grad():
        trained = strategy.policy(batch)
    out = tmp_path / "export"
    manifest = export_checkpoint(run_dir / "checkpoints" / "latest", out)
    assert "vision_tower" in manifest["trainable_modules"]
    assert any("vision_tower" in k for k in manifest["tensors"])
    rebuilt = load_exported_policy(out)
    assert not rebuilt.cfg.freeze_vision
    patch = "vlm.model.vision_tower.embeddings.patch_embedding.weight"
    assert not torch.equal(dict(rebuilt.named_parameters())[patch], dict(init.named_parameters())[patch])
    with torch.no_grad():
        again = rebuilt(batch)
    for name in ("completion", "button_logits", "mouse_logits"):
        assert torch.equal(getattr(trained, name), getattr(again, name)), name


# --- BPT loss and accuracy by chunk position -----------------------------------------------------
def test_bpt_position_sums_average_to_the_overall_bpt_loss(policies):
    policy = policies["how-on"]
    batch = make_batch(policy.cfg, batch_size=3)
    mask = batch.step_mask.clone()
    mask[0, 4:] = False  # unequal counts per position
    batch = replace(batch, step_mask=mask)
    parts = policy.loss(policy(batch), batch)
    metrics = bpt_position_metrics({k: float(v) for k, v in parts.extras.items()})
    C = batch.chunk_len
    assert set(metrics) == {f"bpt_{m}_pos{i}" for m in ("loss", "acc") for i in range(C)}
    counts = [float(parts.extras[f"bpt_count_pos{i}"]) for i in range(C)]
    assert counts == [3.0] * 4 + [2.0] * (C - 4)
    overall = float(parts.sums["bpt"].detach() / parts.counts["bpt"])
    weighted = sum(metrics[f"bpt_loss_pos{i}"] * counts[i] for i in range(C)) / sum(counts)
    assert abs(weighted - overall) < 1e-6 * max(1.0, overall)
    acc = sum(metrics[f"bpt_acc_pos{i}"] * counts[i] for i in range(C)) / sum(counts)
    assert abs(acc - float(parts.extras["bpt_correct"]) / float(parts.counts["bpt"])) < 1e-9
    assert not any(k.startswith("bpt_") for k in policies["binary"].loss(policies["binary"](batch), batch).extras)


def test_metrics_jsonl_has_bpt_by_position(vision_run):
    _, run_dir = vision_run
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert records and all(f"bpt_loss_pos{i}" in r and f"bpt_acc_pos{i}" in r for r in records for i in range(6))
    assert not any(k.startswith("bpt_sum_pos") for k in records[0])  # raw sums stay internal
