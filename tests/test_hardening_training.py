"""Hardening of training, checkpoints and export: each test pins one refusal of issue 9 (items 3-8, 10).

One tiny 1-rank in-process run (2 steps, a checkpoint per step) is shared by the module; tests that
damage it work on a copy. Only the lock and the 2-rank refusal start real processes.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_training import ENV, ROOT, base_args, torchrun

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.export.loader import ExportError, load_exported_policy
from prismatic_cab.training import checkpoint as checkpoint_module
from prismatic_cab.training.checkpoint import CheckpointError
from prismatic_cab.training.checksums import CHECKSUMS, describe
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.training.nonfinite import NonFiniteError
from prismatic_cab.training.run_dir import RunDirError, RunDirLock
from prismatic_cab.training.strategy import FSDPStrategy

EXPORT = ROOT / "vla_scripts" / "export.py"


def run(shards, run_dir, strategy=FSDPStrategy, **overrides):
    """Train one rank in this process; returns the strategy."""
    overrides = {"max_steps": 2, "save_interval": 1, **overrides}
    cfg = parse_cli(TrainConfig, base_args(shards, run_dir, **overrides))
    ctx = init_distributed(cfg.device, cfg.backend, cfg.replicate_degree)
    try:
        s = strategy(cfg, ctx)
        s.train()
        return s
    finally:
        ctx.teardown()


@pytest.fixture(scope="module")
def trained(demo_shards, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("trained") / "run"
    run(demo_shards, run_dir)
    return run_dir


@pytest.fixture
def copy(trained, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(trained, dst)
    return dst


@pytest.fixture
def logged():
    """Messages of the training and checkpoint loggers (they do not propagate to the root logger)."""
    records = []

    class Collect(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler = Collect()
    loggers = [logging.getLogger(n) for n in ("train", "checkpoint")]
    for lg in loggers:
        lg.addHandler(handler)
    yield records
    for lg in loggers:
        lg.removeHandler(handler)


def ckpt(run_dir, step=2) -> Path:
    return Path(run_dir) / "checkpoints" / f"step-{step:06d}"


def latest(run_dir) -> str:
    return (Path(run_dir) / "checkpoints" / "latest").read_text().strip()


def rehash(folder: Path) -> None:
    """Make checksums.json agree with the folder's current files (a damage the checksums cannot see)."""
    files = json.loads((folder / CHECKSUMS).read_text())
    files["files"] = describe([folder / n for n in files["files"]])
    (folder / CHECKSUMS).write_text(json.dumps(files))


def cli_export(checkpoint, out):
    return subprocess.run([sys.executable, str(EXPORT), "--checkpoint", str(checkpoint), "--out", str(out)],
                          capture_output=True, text=True, env=ENV, cwd=ROOT)


def one_error_line(stderr: str) -> str:
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr[-3000:]
    return lines[0]


# --- item 3: run dirs ------------------------------------------------------------------------------
def test_a_fresh_start_in_a_used_run_dir_is_refused_and_changes_nothing(copy, demo_shards):
    metrics = (copy / "metrics.jsonl").read_text()
    shutil.copytree(copy, copy.parent / "no_latest")
    (copy.parent / "no_latest" / "checkpoints" / "latest").unlink()  # complete step dirs, no pointer
    for run_dir in (copy, copy.parent / "no_latest"):
        with pytest.raises(RunDirError, match=r"is not empty \(checkpoints, config.json.*--resume true.*--overwrite"):
            run(demo_shards, run_dir, **{"model.completion.K": 40})
    only_metrics = copy.parent / "only_metrics"
    only_metrics.mkdir()
    (only_metrics / "metrics.jsonl").write_text(metrics)
    with pytest.raises(RunDirError, match="is not empty"):
        run(demo_shards, only_metrics)
    assert (only_metrics / "metrics.jsonl").read_text() == metrics and (copy / "metrics.jsonl").read_text() == metrics
    run(demo_shards, copy, max_steps=1, overwrite="true")  # asked for: starts afresh
    assert latest(copy) == "step-000001" and not ckpt(copy, 2).exists()
    assert len((copy / "metrics.jsonl").read_text().splitlines()) == 1


def test_latest_must_name_a_step_of_its_own_run(copy, demo_shards, tmp_path):
    (copy / "checkpoints" / "latest").write_text(f"{ckpt(tmp_path / 'elsewhere')}\n")
    with pytest.raises(CheckpointError, match="expected the name of a step folder of this run"):
        run(demo_shards, copy, resume="true")
    (copy / "checkpoints" / "latest").write_text("../../other/checkpoints/step-000002\n")
    with pytest.raises(CheckpointError, match="expected the name of a step folder"):
        export_checkpoint(copy / "checkpoints" / "latest", tmp_path / "export")


HOLD = "import sys, time; from prismatic_cab.training.run_dir import RunDirLock; RunDirLock(sys.argv[1]).acquire(); " \
       "print('held', flush=True); time.sleep(600)"


def test_a_second_run_is_refused_naming_the_holder_and_a_dead_holder_is_taken_over(demo_shards, tmp_path, logged):
    run_dir = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunDirError, match=rf"in use by another training run \(pid {holder.pid} on host "
                                              rf"{os.uname().nodename}"):
            run(demo_shards, run_dir)
        proc = torchrun(2, base_args(demo_shards, run_dir), check=False)  # every rank refuses, none trains
        assert proc.returncode != 0 and f"pid {holder.pid}" in proc.stderr
        assert not (run_dir / "metrics.jsonl").exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    run(demo_shards, run_dir, max_steps=1)  # the killed holder's lock is stale: taken over
    assert any(f"took over the stale lock of pid {holder.pid}" in m for m in logged)
    assert (run_dir / ".lock").read_text() == ""  # released on exit
    RunDirLock(run_dir).acquire().release()


# --- item 4: non-finite training -------------------------------------------------------------------
@pytest.mark.parametrize("args, field", [
    (["--optimizer.lr", "inf"], "optimizer.lr"), (["--optimizer.lr", "nan"], "optimizer.lr"),
    (["--optimizer.betas", "[2.0, 0.999]"], "optimizer.betas"), (["--optimizer.eps", "0"], "optimizer.eps"),
    (["--optimizer.weight_decay=-inf"], "optimizer.weight_decay"),
    (["--optimizer.max_grad_norm", "nan"], "optimizer.max_grad_norm"),
    (["--optimizer.warmup_ratio", "nan"], "optimizer.warmup_ratio"),
    (["--optimizer.type", "adafactor", "--optimizer.beta2_decay", "0.5"], "optimizer.beta2_decay"),
    (["--optimizer.type", "adafactor", "--optimizer.eps2", "inf"], "optimizer.eps2"),
    (["--optimizer.type", "apollo", "--optimizer.scale", "inf"], "optimizer.scale"),
    (["--optimizer.type", "apollo-mini", "--optimizer.betas", "[0.9, 1.0]"], "optimizer.betas"),
])
def test_optimizer_fields_out_of_range_are_refused(args, field):
    with pytest.raises(ValueError, match=rf"{field.replace('.', r'.')}: expected"):
        parse_cli(TrainConfig, args)


class NaNLossAtStep2(FSDPStrategy):
    def setup(self):
        super().setup()
        loss = self.policy.loss

        def poisoned(out, batch):
            parts = loss(out, batch)
            if self.step + 1 == 2:
                parts.sums["mouse"] = parts.sums["mouse"] * float("nan")
            return parts

        self.policy.loss = poisoned


class NaNGradNormAtStep2(FSDPStrategy):
    def clip_gradients(self, params, max_norm):
        norm = super().clip_gradients(params, max_norm)
        return norm * float("inf") if self.step + 1 == 2 else norm


class NaNWeightAfterStep1(FSDPStrategy):
    def save(self):
        with torch.no_grad():
            self.params[0].to_local().view(-1)[0] = float("nan")
        super().save()


@pytest.mark.parametrize("strategy, message", [
    (NaNLossAtStep2, r"step 2: non-finite loss \(loss_mouse=nan\); stopped before the update"),
    (NaNGradNormAtStep2, r"step 2: non-finite gradient norm \(inf\)"),
])
def test_a_non_finite_step_stops_before_the_update_and_is_never_saved(demo_shards, tmp_path, strategy, message):
    with pytest.raises(NonFiniteError, match=message):
        run(demo_shards, tmp_path / "run", strategy=strategy, max_steps=3)
    assert latest(tmp_path / "run") == "step-000001" and not ckpt(tmp_path / "run", 2).exists()
    assert not list((tmp_path / "run" / "checkpoints").glob("*.tmp"))
    assert len((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()) == 1


def test_non_finite_weights_are_never_saved(demo_shards, tmp_path):
    with pytest.raises(NonFiniteError, match=r"step 1: non-finite values in .*; checkpoint not written"):
        run(demo_shards, tmp_path / "run", strategy=NaNWeightAfterStep1)
    assert not (tmp_path / "run" / "checkpoints" / "latest").exists()


# --- items 5 and 6: corrupt, truncated and unwritable checkpoints ----------------------------------
def test_checksums_cover_every_file_of_a_checkpoint(trained):
    listed = set(json.loads((ckpt(trained) / CHECKSUMS).read_text())["files"])
    assert listed == {".metadata", "train_state.json", "__0_0.distcp", "rng-rank0.pt"}


def test_overwritten_bytes_in_a_shard_are_refused_by_resume_and_export(copy, demo_shards, tmp_path):
    from torch.distributed.checkpoint import FileSystemReader

    storage = FileSystemReader(str(ckpt(copy))).read_metadata().storage_data
    where = next(v for k, v in sorted(storage.items(), key=lambda kv: kv[0].fqn) if k.fqn.startswith("model."))
    shard = ckpt(copy) / where.relative_path
    data = bytearray(shard.read_bytes())
    start = where.offset + where.length // 2 // 4 * 4
    data[start : start + 8] = b"\xff" * 8  # two float32 NaNs inside a model weight
    shard.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"corrupt checkpoint: .*__0_0\.distcp: content does not match"):
        run(demo_shards, copy, resume="true")
    line = one_error_line(cli_export(copy / "checkpoints" / "latest", tmp_path / "export").stderr)
    assert "__0_0.distcp: content does not match checksums.json" in line
    rehash(ckpt(copy))  # even when the checksums agree, NaN weights are never exported or resumed
    with pytest.raises(CheckpointError, match="non-finite values"):
        export_checkpoint(ckpt(copy), tmp_path / "export")


def test_a_truncated_shard_is_one_clear_line(copy, demo_shards, tmp_path):
    shard = ckpt(copy) / "__0_0.distcp"
    shard.write_bytes(shard.read_bytes()[:100])  # cut inside the first weights
    with pytest.raises(CheckpointError, match="truncated or replaced"):
        run(demo_shards, copy, resume="true")
    rehash(ckpt(copy))  # checksums agree with the damage: DCP's own CheckpointException must be caught
    with pytest.raises(CheckpointError, match=r"cannot be loaded into this model/optimizer \(rank 0: "):
        run(demo_shards, copy, resume="true")
    line = one_error_line(cli_export(ckpt(copy), tmp_path / "export").stderr)
    assert "step-000002: cannot be read (rank 0: " in line


def test_a_truncated_train_state_names_the_file(copy, demo_shards):
    state = ckpt(copy) / "train_state.json"
    state.write_text(state.read_text()[:40])
    with pytest.raises(CheckpointError, match=r"train_state\.json: not valid JSON"):
        run(demo_shards, copy, resume="true")


def _no_space_at_step_2(monkeypatch):
    save = checkpoint_module.dcp.save

    def full_disk(state, checkpoint_id):
        if checkpoint_id.endswith("step-000002.tmp"):
            err = OSError(errno.ENOSPC, "No space left on device")
            raise checkpoint_module.CheckpointException("save failed", {0: (err, None)})
        return save(state, checkpoint_id=checkpoint_id)

    monkeypatch.setattr(checkpoint_module.dcp, "save", full_disk)


def test_a_full_disk_during_a_save_is_one_line_and_keeps_the_previous_checkpoint(demo_shards, tmp_path,
                                                                                monkeypatch, logged):
    _no_space_at_step_2(monkeypatch)
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(checkpoint_module.shutil, "disk_usage", lambda p: usage._replace(free=1000))
    run_dir = tmp_path / "run"
    with pytest.raises(CheckpointError, match=rf"^checkpoint step 2 could not be written to {run_dir}: no space left "
                                              r"\(0\.0 MB free, the last checkpoint took [\d.]+ MB\)$"):
        run(demo_shards, run_dir, max_steps=3)
    assert latest(run_dir) == "step-000001" and not (run_dir / "checkpoints" / "step-000002.tmp").exists()
    warned = [m for m in logged if "MB free, less than the last checkpoint's" in m]
    assert len(warned) == 1 and "saving step 2 may run out of space" in warned[0]


def test_a_real_full_disk_is_one_line(demo_shards, tmp_path):
    mount = tmp_path / "small"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=12m", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "train.py"),
                               *base_args(demo_shards, mount / "run", max_steps=4, save_interval=1, keep_last=5)],
                              capture_output=True, text=True, env=ENV, cwd=ROOT)
        assert proc.returncode == 2
        line = one_error_line("\n".join(x for x in proc.stderr.splitlines() if "| INFO |" not in x and
                                        "| WARNING |" not in x))
        assert "could not be written to" in line and "no space left (" in line and "MB free" in line
        assert (mount / "run" / "checkpoints" / "latest").is_file()
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


# --- item 7: resume keeps the run ------------------------------------------------------------------
def test_resume_refuses_changed_training_fields_unless_listed(copy, demo_shards, logged):
    for field, value in (("optimizer.lr", 0.1), ("max_steps", 3), ("global_batch_size", 8), ("seed", 1),
                         ("optimizer.betas", "[0.8, 0.99]")):
        overrides = {"max_steps": 2, field: value}
        with pytest.raises(ValueError, match=rf"{field.replace('.', r'.')} is .* in the checkpoint, .* now; a resume "
                                             rf"keeps .*--resume_overrides '\[{field}\]'"):
            run(demo_shards, copy, resume="true", **overrides)
    with pytest.raises(ValueError, match="'max_stepz' is not a config field"):
        run(demo_shards, copy, resume="true", resume_overrides="[max_stepz]")
    with pytest.raises(ValueError, match="'model.completion.K' cannot change on resume"):
        run(demo_shards, copy, resume="true", resume_overrides="[model.completion.K]")
    s = run(demo_shards, copy, resume="true", max_steps=3, per_device_batch_size=1, resume_overrides="[max_steps]")
    assert s.step == 3 and any("resume: max_steps: 2 -> 3 (allowed by --resume_overrides)" in m for m in logged)


def test_a_missing_rng_file_is_refused(copy, demo_shards):
    (ckpt(copy) / "rng-rank0.pt").unlink()
    with pytest.raises(CheckpointError, match=r"rng-rank0\.pt: missing \(listed in checksums\.json\)"):
        run(demo_shards, copy, resume="true")
    sums = json.loads((ckpt(copy) / CHECKSUMS).read_text())
    del sums["files"]["rng-rank0.pt"]
    (ckpt(copy) / CHECKSUMS).write_text(json.dumps(sums))
    with pytest.raises(CheckpointError, match=r"rng-rank0\.pt: missing \(rank 0 of the 1 that saved it\)"):
        run(demo_shards, copy, resume="true")


# --- items 5 and 8: exports ------------------------------------------------------------------------
def test_an_edited_export_config_is_refused_naming_the_field(trained, tmp_path):
    out = tmp_path / "export"
    export_checkpoint(ckpt(trained), out)
    config = json.loads((out / "config.json").read_text())
    config["model"]["backbone"]["init_seed"] = 1  # would silently rebuild another frozen base
    (out / "config.json").write_text(json.dumps(config))
    with pytest.raises(ExportError, match=r"config\.json: sha256 does not match .*model\.backbone\.init_seed is 0 "
                                          r"in the export, 1 in config\.json"):
        load_exported_policy(out)
    config["model"]["backbone"]["init_seed"] = 0
    config["model"]["completion"]["K"] = 40
    (out / "config.json").write_text(json.dumps(config))
    with pytest.raises(ExportError, match=r"completion_head\.proj\.weight has shape \[20, 64\], but config\.json "
                                          r"builds \[40, 64\]: model\.completion\.K is 20 in the export, 40"):
        load_exported_policy(out, verify=False)
    with pytest.raises(ExportError, match=r"model\.completion\.K is 20 in the export, 40 in config\.json"):
        load_exported_policy(out)


# --- item 10: the frozen vision tower keeps no graph -----------------------------------------------
def test_the_vision_tower_runs_without_autograd_during_training():
    from conftest import make_batch, tiny_config

    from prismatic_cab.models import get_policy

    cfg = tiny_config()
    policy = get_policy(cfg).train()
    for p in policy.vision_tower.parameters():  # even if the tower were unfrozen by mistake
        p.requires_grad_(True)
    seen = []
    policy.vision_tower.register_forward_pre_hook(lambda m, a, k: seen.append(torch.is_grad_enabled()),
                                                  with_kwargs=True)
    policy.vision_tower.register_forward_hook(lambda m, a, out: seen.append(out.last_hidden_state))
    batch = make_batch(cfg)
    policy.loss(policy(batch), batch).mean().backward()
    grad_enabled, vision = seen
    assert grad_enabled is False
    assert vision.grad_fn is None and not vision.requires_grad
    assert all(p.grad is None for p in policy.vision_tower.parameters())
    assert any(p.grad is not None for p in policy.projector.parameters())
