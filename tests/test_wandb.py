"""wandb offline, no network: a 2-rank training killed and resumed is one wandb run holding each step once.

Why: a resume used to start a new wandb run (no stored id), so a requeued training showed up as several runs,
each starting mid-curve. The runs are read back from wandb's own offline files (``run-<id>.wandb``, read by
``training/wandb_run.py``). The trainings are shared with ``test_accelerate.py``, so three cover both files: a
``torchrun`` run (wandb offline) killed after the shards of its last checkpoint were written, its resume by
``accelerate launch --config_file`` (wandb offline), and a fresh ``accelerate launch --multi_gpu`` run with
wandb disabled. The killed run waits before dying until wandb has flushed its file
(``WANDB__TRANSACTION_LOG_FLUSH_INTERVAL``), so the file holds a step past the resumed checkpoint: the resume
must neither send it again nor drop the step whose row wandb still held open.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_training import ROOT, TRAIN, base_args

from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.training import TrainConfig, WandbConfig
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.training.metrics import MetricsLog
from prismatic_cab.training.wandb_run import offline_history

pytest.importorskip("wandb")
pytest.importorskip("accelerate")

WANDB_DIRS = ("WANDB_DIR", "WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR", "WANDB_ARTIFACT_DIR")
TAGS = {"wandb.name": "tiny-4", "wandb.group": "ci", "wandb.tags": "[ci,tiny]"}

# dies right after the shards of step 4 were written (nothing finalised), once wandb has flushed its file
KILLED = """
import os, sys, time
from prismatic_cab.training import checkpoint
orig = checkpoint.dcp.save
def save(state, checkpoint_id):
    orig(state, checkpoint_id=checkpoint_id)
    if checkpoint_id.endswith("step-000004.tmp"):
        time.sleep(1.0)
        os._exit(9)
checkpoint.dcp.save = save
import runpy
runpy.run_path({train!r}, run_name="__main__")
"""

# an accelerate config as `accelerate config` writes it for one machine with 2 processes
ACCELERATE_CONFIG = """compute_environment: LOCAL_MACHINE
debug: false
distributed_type: MULTI_GPU
downcast_bf16: 'no'
gpu_ids: all
machine_rank: 0
main_training_function: main
mixed_precision: 'no'
num_machines: 1
num_processes: 2
rdzv_backend: static
same_network: true
tpu_env: []
tpu_use_cluster: false
tpu_use_sudo: false
use_cpu: false
"""


def isolated_env(root: Path) -> dict:
    """No network, no user config: wandb's and accelerate's folders under ``root`` (so 'writes nothing' is seen)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("WANDB_", "ACCELERATE_", "HF_"))}
    env.update({"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "WANDB_SILENT": "true", "WANDB_DISABLE_GIT": "true",
                "WANDB_ERROR_REPORTING": "false", "WANDB__DISABLE_STATS": "true", "WANDB__DISABLE_MACHINE_INFO": "true",
                "WANDB__TRANSACTION_LOG_FLUSH_INTERVAL": "0.05", "HF_HOME": str(root / "hf")})
    for name in WANDB_DIRS:
        env[name] = str(root / name.lower())
        (root / name.lower()).mkdir(parents=True, exist_ok=True)
    return env


def launch(cmd: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)


def accelerate(*args: str) -> list[str]:
    return [sys.executable, "-m", "accelerate.commands.accelerate_cli", "launch", "--main_process_port", "0", *args]


def torchrun(*args: str) -> list[str]:
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", *args]


def checked(proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    if proc.returncode != 0:
        raise AssertionError(f"launch failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    return proc


def records(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


_RUNS: dict = {}  # the trainings, once per session although two modules use the fixture


@pytest.fixture(scope="session")
def launched(demo_shards, tmp_path_factory):
    """{run, killed, fresh, env, fresh_env} (see the module docstring); ``killed`` is what the killed launch left:
    its metrics records (torchrun's losses of all 4 steps), its wandb rows and its latest checkpoint."""
    if _RUNS:
        return _RUNS
    root = tmp_path_factory.mktemp("launchers")
    env, fresh_env = isolated_env(root / "env_wandb"), isolated_env(root / "env_fresh")
    run = root / "run"
    killed = root / "killed_train.py"
    killed.write_text(KILLED.format(train=str(TRAIN)))
    wandb_args = base_args(demo_shards, run, **{"wandb.mode": "offline", **TAGS})
    proc = launch(torchrun(str(killed), *wandb_args), env)
    assert proc.returncode != 0, proc.stderr[-2000:]
    killed_view = {"records": records(run), "rows": list(wandb_files(run).values()),
                   "latest": (run / "checkpoints" / "latest").read_text().strip()}
    config = root / "accelerate.yaml"
    config.write_text(ACCELERATE_CONFIG)
    checked(launch(accelerate("--config_file", str(config), str(TRAIN), *wandb_args, "--resume", "true"), env))
    fresh = root / "fresh"
    checked(launch(accelerate("--multi_gpu", "--num_processes", "2", str(TRAIN), *base_args(demo_shards, fresh)),
                   fresh_env))
    _RUNS.update(run=run, env=env, killed=killed_view, fresh=fresh, fresh_env=fresh_env)
    return _RUNS


def wandb_files(run_dir: Path) -> dict[str, list[dict]]:
    """{offline folder name: its history rows}, oldest first."""
    out = {}
    for folder in sorted((run_dir / "wandb").glob("offline-run-*")):
        run_id = folder.name.rsplit("-", 1)[1]
        out[folder.name] = offline_history(folder / f"run-{run_id}.wandb")
    return out


def test_a_killed_and_resumed_training_is_one_wandb_run_with_each_step_once(launched, tmp_path):
    run = launched["run"]
    run_id = json.loads((run / "wandb" / "run.json").read_text())["id"]
    killed = launched["killed"]
    assert killed["latest"] == "step-000002"  # the kill came before step 4's checkpoint was complete
    assert [r["step"] for r in killed["records"]] == [1, 2, 3, 4]
    # what the killed process's wandb file holds: a prefix reaching past the resumed step (row 4 was still open)
    assert [[r["_step"] for r in rows] for rows in killed["rows"]] == [[1, 2, 3]]

    files = wandb_files(run)
    assert len(files) == 2 and all(name.endswith(f"-{run_id}") for name in files)  # one run id: one run
    rows = [row for rows in files.values() for row in rows]
    assert sorted(r["_step"] for r in rows) == [1, 2, 3, 4]  # every step, once
    by_step = {r["_step"]: r for r in rows}
    for record in records(run):  # the same names and (bit-identical training) the same losses
        row = by_step[record["step"]]
        assert set(record) <= set(row), set(record) - set(row)
        assert row["loss"] == record["loss"] and row["step"] == record["step"]

    state = json.loads((run / "checkpoints" / "step-000004" / "train_state.json").read_text())
    assert state["wandb_run_id"] == run_id
    export_checkpoint(run / "checkpoints" / "latest", tmp_path / "export")
    assert json.loads((tmp_path / "export" / "config.json").read_text())["wandb_run_id"] == run_id
    assert not any(Path(launched["env"]["WANDB_DIR"]).iterdir())  # the offline files are in the run dir


def test_the_wandb_run_carries_name_group_tags_and_the_resolved_config(launched):
    from prismatic_cab.training.wandb_run import _records

    run = launched["run"]
    newest = sorted((run / "wandb").glob("offline-run-*"))[-1]
    run_id = newest.name.rsplit("-", 1)[1]
    info = next(r.run for r in _records(newest / f"run-{run_id}.wandb") if r.WhichOneof("record_type") == "run")
    assert (info.run_id, info.display_name, info.run_group, list(info.tags)) == (run_id, "tiny-4", "ci",
                                                                                ["ci", "tiny"])
    config = {item.key: json.loads(item.value_json) for item in info.config.update}
    saved = json.loads((run / "config.json").read_text())  # the resolved draccus config the run wrote
    for key in ("model", "optimizer", "max_steps", "resume", "wandb"):
        assert config[key] == {"value": saved[key]} or config[key] == saved[key], key


def test_a_disabled_wandb_writes_nothing(launched, tmp_path):
    reference = launched["fresh"]
    assert not (reference / "wandb").exists()
    assert not any(any(Path(launched["fresh_env"][name]).iterdir()) for name in WANDB_DIRS)
    state = json.loads((reference / "checkpoints" / "step-000004" / "train_state.json").read_text())
    assert state["wandb_run_id"] is None
    export_checkpoint(reference / "checkpoints" / "latest", tmp_path / "export")
    assert json.loads((tmp_path / "export" / "config.json").read_text())["wandb_run_id"] is None


def test_a_resume_replays_what_wandb_never_got_and_merges_records_of_one_step(tmp_path, monkeypatch):
    """The killed process's wandb file had nothing yet (killed before wandb's first flush): the resume sends the
    kept records again; a dev record logged after the training record of its step joins that step's row."""
    for key, value in isolated_env(tmp_path / "env").items():
        monkeypatch.setenv(key, value)
    run = tmp_path / "run"
    (run / "wandb").mkdir(parents=True)
    (run / "wandb" / "run.json").write_text(json.dumps({"id": "replay01"}))
    lines = [{"step": 1, "loss": 3.0}, {"step": 2, "loss": 2.5}, {"step": 2, "dev_loss": 2.75},
             {"step": 3, "loss": 2.0}]  # step 3 is past the resumed checkpoint: dropped, then trained again
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    log = MetricsLog(run, True, 2, WandbConfig(mode="offline"), {"max_steps": 4})
    assert log.wandb_run_id == "replay01"
    log.log({"step": 3, "loss": 2.125})
    log.log({"step": 3, "dev_loss": 2.25})
    with pytest.raises(ValueError, match="step 2 after one of step 3"):
        log.log({"step": 2, "loss": 9.0})
    log.log({"step": 4, "loss": 1.5})
    log.close()
    import wandb
    wandb.teardown()  # its service process, now rather than at pytest's exit (whose streams are closed by then)
    (rows,) = wandb_files(run).values()
    assert [(r["_step"], r.get("loss"), r.get("dev_loss")) for r in rows] == [
        (1, 3.0, None), (2, 2.5, 2.75), (3, 2.125, 2.25), (4, 1.5, None)]


@pytest.mark.parametrize("flag, value, message", [
    ("wandb.tags", "[ok,'']", "wandb.tags"), ("wandb.tags", "[" + "x" * 65 + "]", "wandb.tags"),
    ("wandb.name", "' '", "wandb.name"), ("wandb.mode", "cloud", "wandb.mode"),
])
def test_bad_wandb_flags_are_refused_naming_the_field(flag, value, message):
    with pytest.raises(ValueError, match=message):
        parse_cli(TrainConfig, ["--config_path", str(ROOT / "configs" / "cab_tiny.yaml"), f"--{flag}", value])


def test_wandb_flags_parse():
    cfg = parse_cli(TrainConfig, ["--config_path", str(ROOT / "configs" / "cab_tiny.yaml"),
                                  *[a for k, v in TAGS.items() for a in (f"--{k}", v)]])
    assert (cfg.wandb.name, cfg.wandb.group, cfg.wandb.tags) == ("tiny-4", "ci", ["ci", "tiny"])
