"""Training switches for the testbed study (issue 11): trained vision tower, per-position BPT metrics,
scheduled sampling, t* jitter.

Why: each switch changes what is trained or logged, so each has a test that its default is today's
behaviour exactly and that the switch does what it says (tiny model, one rank, a few seconds each).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from conftest import make_batch, tiny_config
from test_training import in_process

from prismatic_cab.conf import parse_cli
from prismatic_cab.conf.training import AdamWConfig, TrainConfig
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.models import get_policy
from prismatic_cab.models.accounting import parameter_counts
from prismatic_cab.training.memory_plan import memory_plan
from prismatic_cab.training.scheduled_sampling import scheduled_uniforms
from prismatic_cab.training.strategy import bpt_position_metrics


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


# --- scheduled sampling --------------------------------------------------------------------------
def _ss_policy(p: float):
    cfg = tiny_config("how-on")
    return get_policy(replace(cfg, completion=replace(cfg.completion, scheduled_sampling=p))).eval()


def test_scheduled_sampling_off_feeds_the_labels_bit_identically():
    policy = _ss_policy(0.0)
    batch = make_batch(policy.cfg, batch_size=3)
    u = scheduled_uniforms(7, 1, 3, batch.chunk_len, 0, 3)
    assert policy.scheduled_bpt_inputs(batch, u) is batch.bpt_ids
    with torch.no_grad():
        a, b = policy(batch), policy(batch, bpt_inputs=policy.scheduled_bpt_inputs(batch, u))
    assert torch.equal(a.button_logits, b.button_logits) and torch.equal(a.completion, b.completion)


def test_scheduled_sampling_one_feeds_model_samples_not_labels():
    policy = _ss_policy(1.0)
    batch = make_batch(policy.cfg, batch_size=4)
    u = scheduled_uniforms(7, 3, 4, batch.chunk_len, 0, 4)
    inputs = policy.scheduled_bpt_inputs(batch, u)
    with torch.no_grad():
        probs = policy(batch).completion.float().softmax(-1)
    expected = torch.searchsorted(probs.cumsum(-1), u[..., 1:].float(), right=True).squeeze(-1).clamp_max(19)
    assert torch.equal(inputs, expected) and not torch.equal(inputs, batch.bpt_ids)
    assert torch.equal(policy.scheduled_bpt_inputs(batch, u), inputs)  # same uniforms, same tokens
    scrambled = replace(batch, bpt_ids=(batch.bpt_ids + 5) % 20)  # other labels, same fed tokens
    with torch.no_grad():
        a, b = policy(batch, bpt_inputs=inputs), policy(scrambled, bpt_inputs=inputs)
    assert torch.equal(a.button_logits, b.button_logits)  # the labels no longer reach PHASE inputs
    half = _ss_policy(0.5)
    half.load_state_dict(policy.state_dict())
    mixed = half.scheduled_bpt_inputs(batch, u)
    assert torch.equal(mixed, torch.where(u[..., 0] < 0.5, expected, batch.bpt_ids))


def test_scheduled_uniforms_are_a_function_of_seed_step_and_global_row():
    whole = scheduled_uniforms(7, 5, 8, 6, 0, 8)
    assert torch.equal(torch.cat([scheduled_uniforms(7, 5, 8, 6, s, 2) for s in range(0, 8, 2)]), whole)
    assert not torch.equal(scheduled_uniforms(7, 6, 8, 6, 0, 8), whole)
    assert not torch.equal(scheduled_uniforms(8, 5, 8, 6, 0, 8), whole)


def test_scheduled_sampling_needs_how_on():
    with pytest.raises(ValueError, match="model.completion.scheduled_sampling"):
        parse_cli(TrainConfig, ["--model.completion.how_on", "false", "--model.completion.scheduled_sampling", "0.5"])


def test_scheduled_sampling_trains_under_fsdp(demo_shards, tmp_path, monkeypatch):
    from prismatic_cab.models.policy import CaBPolicy

    fed = []
    original = CaBPolicy.scheduled_bpt_inputs

    def spy(self, batch, uniforms):
        out = original(self, batch, uniforms)
        fed.append(not torch.equal(out, batch.bpt_ids))
        return out

    monkeypatch.setattr(CaBPolicy, "scheduled_bpt_inputs", spy)
    strategy = in_process(demo_shards, tmp_path / "run", max_steps=2, save_interval=0,
                          **{"model.completion.scheduled_sampling": "1.0"})
    records = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert len(records) == 2 and all(torch.isfinite(torch.tensor(r["loss"])) for r in records)
    assert strategy.cfg.model.completion.scheduled_sampling == 1.0
    assert len(fed) == 2 * 2 and any(fed)  # every micro-batch of both steps was fed samples


# --- data.t_star_jitter --------------------------------------------------------------------------
def _dataset(shards, jitter: int, seed: int = 7):
    from prismatic_cab.data.dataset import CropDataset
    from prismatic_cab.models.text import ByteTokenizer

    return CropDataset(shards, "train", ByteTokenizer(), 4, 6, 20, 48, 224, seed=seed, t_star_jitter=jitter)


def test_t_star_jitter_shifts_every_label_consistently_and_deterministically(demo_shards):
    from prismatic_cab.completion.bpt import BPTVocab

    clean, off, jit = _dataset(demo_shards, 0), _dataset(demo_shards, 0), _dataset(demo_shards, 3)
    vocab, shifts = BPTVocab(20), []
    for i in range(0, len(clean), 7):
        a, b, c = clean[i], off[i], jit[i]
        for key in a:  # a = 0 is today's dataset exactly
            assert np.array_equal(a[key], b[key]), key
        for key in ("frames", "text_ids", "button_ids", "mouse_ids", "step_mask"):
            assert np.array_equal(a[key], c[key]), key  # only the labels move
        shift = a["event_offset"] - c["event_offset"]  # = jittered t* - clean t*, the same at every step
        assert len(set(shift.tolist())) == 1 and abs(int(shift[0])) <= 3
        assert np.array_equal(c["bpt_ids"], vocab.labels(c["event_offset"]))
        meta = jit.segments[int(jit.examples[i][0])]["meta"]
        assert meta["start"] <= meta["t_star"] + int(shift[0]) < meta["stop"]
        shifts.append(int(shift[0]))
        assert np.array_equal(_dataset(demo_shards, 3)[i]["event_offset"], c["event_offset"])  # (seed, i) only
    assert len(set(shifts)) > 1
    other_seed = [int(_dataset(demo_shards, 3, seed=8).label_t_star(i, jit.segments[int(jit.examples[i][0])]["meta"]))
                  for i in range(0, len(clean), 7)]
    assert other_seed != [int(jit.segments[int(jit.examples[i][0])]["meta"]["t_star"]) + s
                          for i, s in zip(range(0, len(clean), 7), shifts)]


def test_t_star_jitter_is_validated():
    with pytest.raises(ValueError, match="data.t_star_jitter"):
        parse_cli(TrainConfig, ["--data.t_star_jitter", "-1"])
