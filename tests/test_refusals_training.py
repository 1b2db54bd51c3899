"""Training refusals left from the hardening issue (issue 20, case 7): one line per job, and the lease timeout flag.

Why these checks: a corrupt shard read during training (in a DataLoader worker) ended in a
traceback; a refusal under torchrun printed one ``error:`` line per rank; the lease's 15-minute
timeout was a constant. Each is reproduced as a user would meet it: ``train.py``'s ``main`` run
through ``run_cli`` on a corrupted copy of the shards (in this process, one loader worker), the two
ranks of a job (``train.py``'s main with torchrun's ``RANK``/``WORLD_SIZE``) given a bad flag, and a
start into a URL run dir whose lease is 100 s old.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import sys
import time
import uuid

import fsspec
import pytest
from test_training import TRAIN, base_args

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.dataset import ShardError
from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.training.run_dir import hold_run_dir
from prismatic_cab.util.cli import run_cli

MEM = fsspec.filesystem("memory")


@pytest.fixture(scope="module")
def train():
    spec = importlib.util.spec_from_file_location("vla_train_refusals", TRAIN)
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _errors(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error: ")]


def test_a_corrupt_shard_read_by_a_loader_worker_stops_training_with_one_line(demo_shards, tmp_path, train, capsys):
    shards = tmp_path / "shards"
    shutil.copytree(demo_shards, shards)
    manifest = json.loads((shards / "manifest.json").read_text())
    for shard in manifest["shards"]:   # every sample's frames zeroed in place: whichever is read first is bad
        index = json.loads((shards / shard["index"]).read_text())
        with open(shards / shard["name"], "r+b") as f:
            for sample in index["samples"]:
                offset, size = sample["members"]["frames.jpgs"]
                f.seek(offset)
                f.write(b"\0" * size)
    run_dir = tmp_path / "run"
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit:
        run_cli(train.main, base_args(shards, run_dir, max_steps=1, **{"data.num_workers": 1}))
    assert exit.value.code == 2
    err = capsys.readouterr().err
    errors = _errors(err)
    assert len(errors) == 1 and "Traceback" not in err and "DataLoader worker" not in err, err[-3000:]
    assert re.fullmatch(rf"error: {re.escape(str(shards))}/\S+\.tar: sample \S+: frames\.jpgs: corrupt data \(.+\)",
                        errors[0]), errors[0]


def test_a_refusal_of_a_two_rank_job_prints_one_line_and_rank_local_ones_print_anyway(train, tmp_path, monkeypatch,
                                                                                     capsys):
    """The two ranks torchrun starts run ``train.py``'s main through ``run_cli`` with RANK 0 and 1 (here in
    this process, one after the other, as its ``__main__`` does; a bad flag is refused before any process
    group): together they print the line once."""
    args = base_args(tmp_path / "shards", tmp_path / "run", max_steps=0)
    printed = []
    for rank in ("0", "1"):
        monkeypatch.setenv("RANK", rank)
        monkeypatch.setenv("WORLD_SIZE", "2")
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit:
            run_cli(train.main, args)
        assert exit.value.code == 2   # every rank stops with the refusal's exit code ...
        printed += _errors(capsys.readouterr().err)
    (line,) = printed   # ... and only rank 0 says why
    assert line.startswith("error: ") and line.endswith("max_steps: expected an integer >= 1, got 0"), line

    def bad_sample(argv):   # a corrupt sample read by rank 1 alone: rank 0 never saw it, so rank 1 prints it
        raise ShardError("shard-000001.tar: sample k: frames.jpgs is truncated")

    capsys.readouterr()
    with pytest.raises(SystemExit):
        run_cli(bad_sample, [])
    assert _errors(capsys.readouterr().err) == ["error: shard-000001.tar: sample k: frames.jpgs is truncated"]


def test_lease_timeout_s_is_a_training_flag(train, tmp_path, capsys):
    with pytest.raises(ValueError, match="lease_timeout_s: expected a finite number of seconds > 0"):
        parse_cli(TrainConfig, base_args(tmp_path, tmp_path / "run", lease_timeout_s=0))
    url = f"memory://bucket/runs/{uuid.uuid4().hex[:12]}"
    lease = {"host": "other-host", "pid": 4242, "started": "2030-01-01T00:00:00+0000", "token": "theirs",
             "heartbeat": time.time() - 100, "heartbeat_at": "then"}
    MEM.pipe_file(f"{url}/.lease", json.dumps(lease).encode())
    try:
        capsys.readouterr()
        with pytest.raises(SystemExit):   # fresh under a 120 s timeout: refused, naming it
            run_cli(train.main, base_args(tmp_path, url, max_steps=1, lease_timeout_s=120))
        (line,) = _errors(capsys.readouterr().err)
        assert re.search(r"pid 4242 on host other-host, .*last heartbeat 10\d s ago, stale after 120 s\)", line), line
        # stale under a 60 s timeout: taken over (what setup() does with --lease_timeout_s 60)
        held = hold_run_dir(url, 0, resume=False, overwrite=False, log=get_overwatch("train"), lease_timeout_s=60)
        assert json.loads(MEM.cat_file(f"{url}/.lease"))["token"] != "theirs"
        assert "stale after 60 s" in held.takeover_message()
        held.release()
    finally:
        if MEM.exists(url):
            MEM.rm(url, recursive=True)
