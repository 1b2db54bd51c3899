"""Run dirs given as fsspec URLs (issue 12, item 4): training, exact resume, the lease, export, refusals.

fsspec's ``memory://`` filesystem stands in for an object store: no lock, and nothing here relies
on an atomic rename. It lives in this process, so every run is one rank in-process (as in
``test_hardening_training.py``); the 2-rank paths (the refusal broadcast, the collective save)
are the same code as for local run dirs and are covered there. One module-scoped scenario
trains a local reference run, and the same run into a URL that is killed while saving step 4
and then resumed there; most tests read what it left.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import fsspec
import pytest
import torch
from safetensors.torch import load_file
from test_hardening_training import run
from test_training import ROOT, base_args

from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.training import checkpoint as checkpoint_module
from prismatic_cab.training import metrics as metrics_module
from prismatic_cab.training.checkpoint import CheckpointError, validate_checkpoint
from prismatic_cab.training.lease import LEASE_TIMEOUT_S, RunDirLease
from prismatic_cab.training.location import Location
from prismatic_cab.training.metrics import MetricsLog
from prismatic_cab.training.run_dir import RunDirError, hold_run_dir, prepare_run_dir
from prismatic_cab.util.cli import run_cli

MEM = fsspec.filesystem("memory")
FOUR_STEPS = {"max_steps": 4, "save_interval": 2}  # checkpoints at steps 2 and 4


class Killed(BaseException):
    """The process dying in the middle of a save (nothing may catch it)."""


def script(name: str):
    spec = importlib.util.spec_from_file_location(f"vla_{name}", ROOT / "vla_scripts" / f"{name}.py")
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def new_url() -> str:
    return f"memory://bucket/runs/{uuid.uuid4().hex[:12]}"


def text(url: str) -> str:
    return MEM.cat_file(url).decode()


def names(url: str) -> list[str]:
    return sorted(p.rstrip("/").rsplit("/", 1)[-1] for p in MEM.ls(url, detail=False))


def losses_at(url: str) -> list[float]:
    return [json.loads(line)["loss"] for line in text(f"{url}/metrics.jsonl").splitlines()]


def local_losses(run_dir) -> list[float]:
    return [json.loads(line)["loss"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def write_lease(url: str, host: str, pid: int, heartbeat: float) -> bytes:
    record = {"host": host, "pid": pid, "started": "2030-01-01T00:00:00+0000", "token": "theirs",
              "heartbeat": heartbeat, "heartbeat_at": "then"}
    raw = json.dumps(record).encode()
    MEM.pipe_file(f"{url}/.lease", raw)
    return raw


class Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def emit(self, record) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture(scope="module")
def scenario(demo_shards, tmp_path_factory):
    """A local 4-step run; the same run into a URL, killed while saving step 4, then resumed there."""
    reference = tmp_path_factory.mktemp("reference") / "run"
    run(demo_shards, reference, **FOUR_STEPS)
    url, seen = new_url(), {}
    save = checkpoint_module.dcp.save

    def dying_save(state, checkpoint_id, **kwargs):
        save(state, checkpoint_id=checkpoint_id, **kwargs)
        if checkpoint_id.endswith("step-000004"):
            raise Killed  # step 4's shards are written, nothing after them

    def killed_close(self):  # a killed run uploads nothing more; its local spool just stays behind
        shutil.rmtree(self._spool_dir, ignore_errors=True)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(checkpoint_module.dcp, "save", dying_save)
        mp.setattr(RunDirLease, "release", lambda self: None)  # nor does it release its lease
        mp.setattr(MetricsLog, "close", killed_close)
        mp.setattr(metrics_module, "UPLOAD_EVERY_S", 1e9)  # uploads on checkpoint steps only: deterministic
        with pytest.raises(Killed):
            run(demo_shards, url, **FOUR_STEPS)
    seen["latest"] = text(f"{url}/checkpoints/latest").strip()
    seen["step4"] = names(f"{url}/checkpoints/step-000004")
    seen["losses"] = losses_at(url)
    with pytest.raises(CheckpointError) as partial:
        validate_checkpoint(f"{url}/checkpoints/step-000004")
    seen["partial_refused"] = str(partial.value)
    lease = json.loads(text(f"{url}/.lease"))
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    seen["killed_pid"] = proc.pid  # stands for the killed run's pid: on this host, no longer running
    MEM.pipe_file(f"{url}/.lease", json.dumps({**lease, "pid": proc.pid}).encode())

    beats, heartbeat = [], RunDirLease.heartbeat

    def counting(self, force=False):
        beats.append(force)
        heartbeat(self, force)

    collect = Collect()
    logging.getLogger("train").addHandler(collect)
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(RunDirLease, "heartbeat", counting)
            run(demo_shards, url, resume="true", **FOUR_STEPS)
    finally:
        logging.getLogger("train").removeHandler(collect)
    yield {"reference": reference, "url": url, "beats": beats, "warnings": collect.messages, **seen}
    MEM.rm(url, recursive=True)


@pytest.fixture
def url():
    where = new_url()
    yield where
    if MEM.exists(where):
        MEM.rm(where, recursive=True)


def copy_of(src: str) -> str:
    dst = new_url()
    MEM.copy(src, dst, recursive=True)
    return dst


# --- training into a URL ---------------------------------------------------------------------------
def test_a_url_run_dir_holds_checkpoints_metrics_and_config(scenario):
    url = scenario["url"]
    assert names(url) == ["checkpoints", "config.json", "config.yaml", "metrics.jsonl"]  # lease released
    assert names(f"{url}/checkpoints") == ["latest", "step-000002", "step-000004"]  # no .tmp on an object store
    assert text(f"{url}/checkpoints/latest") == "step-000004\n"
    for step in ("step-000002", "step-000004"):
        files = names(f"{url}/checkpoints/{step}")
        assert {"COMPLETE", "checksums.json", ".metadata", "train_state.json", "rng-rank0.pt", "__0_0.distcp"} \
            <= set(files), files
        validate_checkpoint(f"{url}/checkpoints/{step}")
    assert json.loads(text(f"{url}/config.json"))["run_dir"] == url
    assert f"run_dir: {url}" in text(f"{url}/config.yaml")
    assert [json.loads(line)["step"] for line in text(f"{url}/metrics.jsonl").splitlines()] == [1, 2, 3, 4]
    assert not list(ROOT.glob("memory*")) and not list(Path.cwd().glob("memory*"))  # no local folder "memory:"


def test_a_save_killed_on_an_object_store_leaves_latest_on_the_previous_checkpoint(scenario):
    assert scenario["latest"] == "step-000002"  # latest is written last: the commit
    assert "__0_0.distcp" in scenario["step4"] and ".metadata" in scenario["step4"]
    assert "COMPLETE" not in scenario["step4"] and "checksums.json" not in scenario["step4"]
    assert re.search(r"step-000004: incomplete checkpoint \(missing COMPLETE, train_state\.json, checksums\.json\)",
                     scenario["partial_refused"])
    # metrics.jsonl was uploaded at the step-2 checkpoint; later lines lived only in the killed run's spool
    assert scenario["losses"] == local_losses(scenario["reference"])[:2]


def test_resume_from_a_url_is_bit_identical_to_an_uninterrupted_run(scenario, tmp_path):
    assert losses_at(scenario["url"]) == local_losses(scenario["reference"])  # exact, not approximate
    export_checkpoint(scenario["reference"] / "checkpoints" / "latest", tmp_path / "a")
    export_checkpoint(f"{scenario['url']}/checkpoints/latest", tmp_path / "b")
    a, b = (load_file(str(tmp_path / x / "model.safetensors")) for x in "ab")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_killed_runs_lease_was_taken_over_and_refreshed_on_log_and_save_steps(scenario):
    assert any(f"took over the stale lease of pid {scenario['killed_pid']} on host {socket.gethostname()}" in m
               for m in scenario["warnings"]), scenario["warnings"]
    # resumed at step 2: log steps 3 and 4 (throttled refreshes), the save at step 4 (forced)
    assert scenario["beats"] == [False, False, True]


# --- the lease -------------------------------------------------------------------------------------
def test_a_second_start_is_refused_while_the_lease_is_fresh(demo_shards, url, capsys):
    lease = write_lease(url, "other-host", 4242, time.time() - 60)
    train = script("train")
    with pytest.raises(SystemExit) as exit:
        run_cli(train.main, base_args(demo_shards, url, max_steps=1))
    assert exit.value.code == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1
    assert re.fullmatch(rf"error: {url} is in use by another training run \(pid 4242 on host other-host, since "
                        r"2030-01-01T00:00:00\+0000, last heartbeat 6\d s ago, stale after 900 s\); wait for it to "
                        r"finish or use another --run_dir", errors[0]), errors[0]
    assert names(url) == [".lease"] and MEM.cat_file(f"{url}/.lease") == lease  # nothing written, lease untouched


def test_a_stale_lease_is_taken_over_with_a_warning_and_a_lost_lease_stops_the_run(url):
    write_lease(url, "other-host", 4242, time.time() - LEASE_TIMEOUT_S - 5)
    collect = Collect()
    logging.getLogger("train").addHandler(collect)
    try:
        lease = hold_run_dir(Location(url), 0, resume=False, overwrite=False, log=get_overwatch("train"))
    finally:
        logging.getLogger("train").removeHandler(collect)
    assert len(collect.messages) == 1
    assert re.fullmatch(rf"\[rank 0\] {url}/\.lease: took over the stale lease of pid 4242 on host other-host "
                        r"\(last heartbeat 90\d s ago; stale after 900 s, or its pid no longer runs on this host\)",
                        collect.messages[0]), collect.messages
    record = json.loads(text(f"{url}/.lease"))
    assert (record["host"], record["pid"]) == (socket.gethostname(), os.getpid())
    assert time.time() - record["heartbeat"] < 60
    lease.heartbeat()  # throttled: nothing written
    assert json.loads(text(f"{url}/.lease")) == record
    lease.heartbeat(force=True)
    assert json.loads(text(f"{url}/.lease"))["heartbeat"] >= record["heartbeat"]
    with pytest.raises(RunDirError, match="is in use by another training run"):  # our own lease is fresh
        hold_run_dir(url, 0, resume=True, overwrite=False, log=get_overwatch("train"))
    theirs = write_lease(url, "third-host", 77, time.time())  # someone took it while we were thought dead
    with pytest.raises(RunDirError, match=rf"^{url}: lost the run-dir lease while running to pid 77 on host "
                                          r"third-host .*use another --run_dir$"):
        lease.heartbeat(force=True)
    lease.release()
    assert MEM.cat_file(f"{url}/.lease") == theirs  # a successor's lease is never deleted


def test_a_clean_end_releases_the_lease(url):
    lease = hold_run_dir(url, 0, resume=False, overwrite=False, log=get_overwatch("train"))
    assert names(url) == [".lease"]
    lease.release()
    assert not MEM.exists(f"{url}/.lease")
    hold_run_dir(url, 0, resume=False, overwrite=False, log=get_overwatch("train")).release()


# --- refusals and export ---------------------------------------------------------------------------
def test_a_fresh_start_in_a_used_url_run_dir_is_refused_and_overwrite_deletes_only_run_files(scenario, demo_shards):
    url = copy_of(scenario["url"])
    try:
        MEM.pipe_file(f"{url}/notes.txt", b"mine")
        with pytest.raises(RunDirError, match=rf"^{url} is not empty \(checkpoints, config.json, config.yaml, "
                                              r"metrics.jsonl, \.\.\.\): pass --resume true"):
            run(demo_shards, url)
        assert names(f"{url}/checkpoints") == ["latest", "step-000002", "step-000004"]
        assert prepare_run_dir(url, resume=False, overwrite=True) == ["checkpoints", "metrics.jsonl", "config.yaml",
                                                                       "config.json"]
        assert names(url) == ["notes.txt"]
    finally:
        MEM.rm(url, recursive=True)


def test_export_reads_a_url_checkpoint(scenario, tmp_path, capsys):
    export = script("export")
    summary = export.main(["--checkpoint", f"{scenario['url']}/checkpoints/latest", "--out", str(tmp_path / "e")])
    assert summary["step"] == 4
    manifest = json.loads((tmp_path / "e" / "manifest.json").read_text())
    assert manifest["source_checkpoint"] == f"{scenario['url']}/checkpoints/step-000004"
    local = export_checkpoint(scenario["reference"] / "checkpoints" / "latest", tmp_path / "l")
    assert manifest["sha256"] == local["sha256"]  # the same weights, byte for byte


def test_a_step_folder_without_its_checksum_manifest_is_refused(scenario, demo_shards, tmp_path):
    url = copy_of(scenario["url"])
    try:
        MEM.rm(f"{url}/checkpoints/step-000004/checksums.json")
        missing = r"step-000004: incomplete checkpoint \(missing checksums\.json\)"
        with pytest.raises(CheckpointError, match=missing):
            export_checkpoint(f"{url}/checkpoints/latest", tmp_path / "e")
        with pytest.raises(CheckpointError, match=missing):
            run(demo_shards, url, resume="true", **FOUR_STEPS)
        assert not (tmp_path / "e").exists()
    finally:
        MEM.rm(url, recursive=True)


@pytest.mark.parametrize("where, message", [
    ("https://example.org/run", r"run_dir: https://example.org/run is read-only over http\(s\); expected a local "
                                r"folder or a writable fsspec URL"),
    ("nosuchproto://x/run", r"run_dir: cannot open 'nosuchproto://x/run' with fsspec .*expected a local folder or an "
                            r"fsspec URL"),
    ("file://relative/run", r"run_dir: expected file:///absolute/path, got 'file://relative/run'"),
])
def test_unusable_run_dir_urls_are_one_line_naming_the_field(demo_shards, where, message):
    with pytest.raises(ValueError, match=message):
        run(demo_shards, where)


def test_a_file_url_is_the_local_folder(tmp_path):
    where = Location(f"file://{tmp_path}/run")
    assert where.local == tmp_path / "run" and where.renames_atomically
    lock = hold_run_dir(where, 0, resume=False, overwrite=False, log=get_overwatch("train"))
    assert (tmp_path / "run" / ".lock").is_file()  # the flock of a local run dir, not a lease
    lock.release()
