"""Distributed training on CPU/gloo with 2 ranks: equivalence, exact resume, export, refusals, crash safety."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.export.exporter import export_checkpoint, trainable_state
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.models import get_policy
from prismatic_cab.training.checkpoint import CheckpointError
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.strategy import FSDPStrategy

ROOT = Path(__file__).parents[1]
TRAIN = ROOT / "vla_scripts" / "train.py"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}


def base_args(shards, run_dir, **overrides):
    args = {"config_path": str(ROOT / "configs" / "cab_tiny.yaml"), "data_root": str(shards), "run_dir": str(run_dir),
            "max_steps": 4, "global_batch_size": 4, "per_device_batch_size": 2, "save_interval": 2,
            "data.num_workers": 0, "optimizer.lr": 1e-3, "optimizer.warmup_ratio": 0.0}
    args.update(overrides)
    out = []
    for k, v in args.items():
        out += [f"--{k}", str(v)]
    return out


def torchrun(nproc, args, script=TRAIN, check=True):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}", str(script),
           *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=ROOT)
    if check and proc.returncode != 0:
        raise AssertionError(f"torchrun failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    return proc


def losses(run_dir):
    return [json.loads(line)["loss"] for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def exported(run_dir, out):
    export_checkpoint(Path(run_dir) / "checkpoints" / "latest", out)
    return load_file(str(Path(out) / "model.safetensors"))


def initial_weights(config_path=str(ROOT / "configs" / "cab_tiny.yaml")):
    cfg = parse_cli(TrainConfig, ["--config_path", config_path])
    return trainable_state(get_policy(cfg.model))


# the progress baseline supervises pre-event steps only, and steps past a segment's end are masked: the ranks'
# target counts differ, so normalising by a rank's *local* count instead of the global one changes the steps
UNEQUAL = {"config_path": str(ROOT / "configs" / "baseline_progress_tiny.yaml")}


def test_the_equivalence_runs_have_unequal_target_counts_per_rank(demo_shards):
    from prismatic_cab.data.collate import Collator
    from prismatic_cab.data.dataset import CropDataset
    from prismatic_cab.data.loader import ShardLoader
    from prismatic_cab.models import get_text_tokenizer
    from prismatic_cab.training.labels import dataset_bpt_window

    cfg = parse_cli(TrainConfig, base_args(demo_shards, "unused", **UNEQUAL))
    policy, tokenizer = get_policy(cfg.model), get_text_tokenizer(cfg.model)
    dataset = CropDataset(cfg.shard_root, "train", tokenizer, cfg.model.num_frames, cfg.model.chunk_len,
                          dataset_bpt_window(cfg), cfg.model.max_text_len, cfg.model.backbone.image_size, seed=cfg.seed)
    counts = []  # per step: each rank's target count over its 2 micro-batches (2 ranks x 1 x 2 accumulation)
    loaders = [ShardLoader(dataset, Collator(tokenizer.pad_id), 4, 1, cfg.seed, r, 2) for r in range(2)]
    for _ in range(cfg.max_steps):
        counts.append([sum(float(policy.target_count(ld.next_microbatch()[2])) for _ in range(2)) for ld in loaders])
    assert sum(a != b for a, b in counts) >= cfg.max_steps // 2, counts


# AdamW, the default: the loop's global normalisation and accumulation do not depend on the optimizer; every
# optimizer's own DTensor-shard arithmetic is checked 2 ranks vs 1 process in test_optimizers (a parametrisation over
# the optimizers cost ~25 s of the 15-minute CI budget per optimizer for no extra path of the loop).
@pytest.mark.parametrize("optimizer", ["adamw"])
def test_one_rank_and_two_ranks_with_accumulation_take_the_same_steps(demo_shards, tmp_path, optimizer):
    one, two = tmp_path / "one", tmp_path / "two"
    torchrun(1, base_args(demo_shards, one, per_device_batch_size=4, **{"optimizer.type": optimizer}, **UNEQUAL))
    torchrun(2, base_args(demo_shards, two, per_device_batch_size=1, **{"optimizer.type": optimizer},
                          **UNEQUAL))  # 2 x 1 x 2
    la, lb = losses(one), losses(two)
    assert len(la) == len(lb) == 4
    for a, b in zip(la, lb):
        assert abs(a - b) <= 1e-5 * abs(a)
    wa, wb, w0 = exported(one, tmp_path / "ea"), exported(two, tmp_path / "eb"), initial_weights(UNEQUAL["config_path"])
    moved = 0
    for k in wa:
        assert (wa[k] - wb[k]).norm() <= 1e-5 * wa[k].norm() + 1e-12, k
        moved += int(not torch.equal(wa[k], w0[k]))
    assert moved > len(wa) // 2  # the comparison is about real updates, not untouched weights


def rewind_to_step_2(reference_run, dst):
    shutil.copytree(reference_run, dst)
    shutil.rmtree(dst / "checkpoints" / "step-000004")
    (dst / "checkpoints" / "latest").write_text("step-000002\n")
    return dst


def test_resume_is_bit_identical_on_the_same_world_size(reference_run, demo_shards, tmp_path):
    run = rewind_to_step_2(reference_run, tmp_path / "resumed")
    torchrun(2, base_args(demo_shards, run, resume="true"))
    assert losses(run) == losses(reference_run)  # exact, not approximate
    a, b = exported(reference_run, tmp_path / "ea"), exported(run, tmp_path / "eb")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_onto_one_rank(reference_run, demo_shards, tmp_path):
    run = rewind_to_step_2(reference_run, tmp_path / "one_rank")
    torchrun(1, base_args(demo_shards, run, resume="true", per_device_batch_size=4))
    for a, b in zip(losses(run), losses(reference_run)):
        assert abs(a - b) <= 1e-5 * abs(b)


CRASH = """
import os, sys
from prismatic_cab.training import checkpoint
orig = checkpoint.dcp.save
def save(state, checkpoint_id):
    orig(state, checkpoint_id=checkpoint_id)
    if checkpoint_id.endswith("step-000004.tmp"):
        os._exit(9)  # killed in the middle of a save: shards written, nothing finalised
checkpoint.dcp.save = save
sys.argv = [sys.argv[0], *sys.argv[1:]]
import runpy
runpy.run_path({train!r}, run_name="__main__")
"""


def test_a_run_killed_during_a_save_resumes_from_the_previous_checkpoint(reference_run, demo_shards, tmp_path):
    script = tmp_path / "crashing_train.py"
    script.write_text(CRASH.format(train=str(TRAIN)))
    run = tmp_path / "crashed"
    proc = torchrun(2, base_args(demo_shards, run), script=script, check=False)
    assert proc.returncode != 0
    ckpts = run / "checkpoints"
    assert (ckpts / "latest").read_text().strip() == "step-000002"
    assert (ckpts / "step-000004.tmp").is_dir() and not (ckpts / "step-000004").exists()
    torchrun(2, base_args(demo_shards, run, resume="true"))
    assert losses(run) == losses(reference_run)
    assert (ckpts / "latest").read_text().strip() == "step-000004"


def in_process(shards, run_dir, **overrides):
    """One rank in this process (HashStore, no network); returns the strategy after training."""
    cfg = parse_cli(TrainConfig, base_args(shards, run_dir, **overrides))
    ctx = init_distributed(cfg.device, cfg.backend, cfg.replicate_degree)
    try:
        strategy = FSDPStrategy(cfg, ctx)
        strategy.train()
        return strategy
    finally:
        ctx.teardown()


def test_the_training_data_flags_reach_the_training_dataset_and_not_the_dev_one(demo_shards, dev_shards, tmp_path,
                                                                                monkeypatch):
    from prismatic_cab.training import strategy as strategy_module

    seen = []

    class Recorded(strategy_module.CropDataset):
        def __init__(self, root, *args, **kwargs):
            seen.append((str(root), kwargs.get("task_balance", False)))
            super().__init__(root, *args, **kwargs)

    monkeypatch.setattr(strategy_module, "CropDataset", Recorded)
    in_process(demo_shards, tmp_path / "run", dev_shards=dev_shards, max_steps=1, **{"data.task_balance": "true"})
    assert seen == [(str(demo_shards), True), (str(dev_shards), False)]


@pytest.mark.parametrize("button_head", ["joint", "factorised"])
def test_export_round_trip_is_bit_exact(demo_shards, tmp_path, button_head):
    strategy = in_process(demo_shards, tmp_path / "run", max_steps=2, **{"model.button_head": button_head})
    batch = strategy.loader.collate([strategy.loader.dataset[i] for i in (0, 3, 7)])
    with torch.no_grad():
        trained = strategy.policy(batch)
    out = tmp_path / "export"
    manifest = export_checkpoint(tmp_path / "run" / "checkpoints" / "latest", out)
    assert not any("vision_tower" in k or "embed_tokens" in k or "lm_head" in k for k in manifest["tensors"])
    assert {"decoder_layers", "projector", "suffix_embeddings", "button_head"} <= set(manifest["trainable_modules"])
    rebuilt = load_exported_policy(out)
    assert type(rebuilt.button_head) is type(strategy.policy.button_head)
    with torch.no_grad():
        again = rebuilt(batch)
    assert torch.equal(trained.completion, again.completion)
    assert torch.equal(trained.button_logits, again.button_logits)
    assert torch.equal(trained.mouse_logits, again.mouse_logits)
    (out / "model.safetensors").write_bytes((out / "model.safetensors").read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(ValueError, match="sha256"):
        load_exported_policy(out)


def test_bad_checkpoints_are_refused(demo_shards, tmp_path):
    run = tmp_path / "run"
    with pytest.raises(CheckpointError, match="no complete checkpoint"):
        in_process(demo_shards, run, resume="true")
    in_process(demo_shards, run, max_steps=2)
    with pytest.raises(ValueError, match="is not empty.*--resume true.*--overwrite true"):
        in_process(demo_shards, run, max_steps=2)
    with pytest.raises(CheckpointError, match=r"different model: model\.completion\.K"):
        in_process(demo_shards, run, max_steps=3, resume="true", **{"model.completion.K": 30})
    with pytest.raises(CheckpointError, match="different optimizer_type"):
        in_process(demo_shards, run, max_steps=3, resume="true", **{"optimizer.type": "adafactor"})
    (run / "checkpoints" / "step-000002" / ".metadata").unlink()
    with pytest.raises(CheckpointError, match="incomplete checkpoint"):
        in_process(demo_shards, run, max_steps=3, resume="true")


@pytest.mark.parametrize("overrides, message", [
    ({"global_batch_size": 6, "per_device_batch_size": 4}, "not a multiple"),
    ({"replicate_degree": 2}, "replicate_degree"),
    ({"data_root": "/nonexistent/shards"}, "no manifest.json"),
    ({"max_steps": 0}, "max_steps"),
])
def test_bad_flag_combinations_are_refused(demo_shards, tmp_path, overrides, message):
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        in_process(demo_shards, tmp_path / "run", **overrides)


def test_two_rank_cli_reports_metrics(reference_run):
    rows = [json.loads(line) for line in (reference_run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3, 4]
    for key in ("loss", "loss_bpt", "loss_button", "loss_mouse", "bpt_accuracy", "lr", "grad_norm", "samples_per_s",
                "tokens_per_s", "data_wait_frac", "peak_memory_bytes"):
        assert key in rows[-1], key
    assert (reference_run / "config.yaml").is_file() and (reference_run / "config.json").is_file()
    saved = sorted(p.name for p in (reference_run / "checkpoints").iterdir())
    assert saved == ["latest", "step-000002", "step-000004"]


def test_hsdp_mesh_takes_the_same_steps(reference_run, demo_shards, tmp_path):
    run = tmp_path / "hsdp"
    torchrun(2, base_args(demo_shards, run, replicate_degree=2))  # 2 replicas x 1 shard
    for a, b in zip(losses(run), losses(reference_run)):
        assert abs(a - b) <= 1e-5 * abs(b)


def test_activation_checkpointing_does_not_change_the_losses(demo_shards, tmp_path):
    plain = in_process(demo_shards, tmp_path / "plain", max_steps=2, save_interval=0)
    ckpt = in_process(demo_shards, tmp_path / "ac", max_steps=2, save_interval=0, activation_checkpointing="true")
    assert ckpt.policy.decoder.gradient_checkpointing
    for a, b in zip(losses(tmp_path / "plain"), losses(tmp_path / "ac")):
        assert abs(a - b) <= 1e-6 * abs(a)
    assert plain.step == ckpt.step == 2
