"""``accelerate launch``: the same 2-rank training as torchrun, bit for bit; what it would double is refused.

Why: many Prismatic/OpenVLA users launch with ``accelerate launch``, and whether that worked was unknown. The
trainings come from ``test_wandb.launched`` (shared, so three trainings serve both files): a torchrun run whose
records of all 4 steps are the reference, its resume by ``accelerate launch --config_file`` (a config as
``accelerate config`` writes it), and a fresh ``accelerate launch --multi_gpu --num_processes 2`` run. On gloo.
"""

from __future__ import annotations

import subprocess

import pytest
import torch
from test_training import ROOT, exported, losses
from test_wandb import accelerate, isolated_env, launched  # noqa: F401 (a fixture)

from prismatic_cab.training.distributed import check_accelerate_env

pytest.importorskip("accelerate")


def reference_losses(launched):  # noqa: F811
    return [r["loss"] for r in launched["killed"]["records"]]


def test_accelerate_launch_trains_bit_identically_to_torchrun(launched):  # noqa: F811
    assert len(reference_losses(launched)) == 4
    assert losses(launched["fresh"]) == reference_losses(launched)  # exact, not approximate


def test_accelerate_launch_with_a_config_file_resumes_bit_identically(launched, tmp_path):  # noqa: F811
    assert launched["killed"]["latest"] == "step-000002"
    assert losses(launched["run"]) == reference_losses(launched)
    a, b = exported(launched["fresh"], tmp_path / "ea"), exported(launched["run"], tmp_path / "eb")
    assert all(torch.equal(a[k], b[k]) for k in a)


# the variables accelerate launch sets (accelerate/utils/launch.py) for options that would double the stack's work
REFUSED = [
    ({"ACCELERATE_USE_FSDP": "true", "FSDP_VERSION": "2"}, "--use_fsdp"),
    ({"ACCELERATE_USE_DEEPSPEED": "true"}, "--use_deepspeed"),
    ({"ACCELERATE_USE_MEGATRON_LM": "true"}, "--use_megatron_lm"),
    ({"ACCELERATE_USE_PARALLELISM_CONFIG": "true"}, "--use_parallelism_config"),
    ({"ACCELERATE_MIXED_PRECISION": "bf16"}, "--mixed_precision bf16"),
    ({"ACCELERATE_DYNAMO_BACKEND": "INDUCTOR"}, "--dynamo_backend inductor"),
]
# a torchrun-style launch of accelerate's (--multi_gpu): what it sets when nothing is asked of it
MULTI_GPU = {"ACCELERATE_MIXED_PRECISION": "no", "ACCELERATE_DYNAMO_BACKEND": "NO", "ACCELERATE_DYNAMO_MODE": "default",
             "RANK": "0", "LOCAL_RANK": "0", "WORLD_SIZE": "2", "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": "29500"}
# accelerate launch --cpu --num_processes 2: its simple launcher runs the script once, with no rank variables
SIMPLE_CPU = {"ACCELERATE_USE_CPU": "True", "ACCELERATE_MIXED_PRECISION": "no", "ACCELERATE_DYNAMO_BACKEND": "NO",
              "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": "29500"}


@pytest.mark.parametrize("env, option", REFUSED)
def test_accelerate_options_the_stack_does_itself_are_refused_naming_the_option(env, option):
    with pytest.raises(ValueError, match=f"accelerate launch {option}"):
        check_accelerate_env({**MULTI_GPU, **env}, "auto")


def test_plain_accelerate_launches_pass_and_cpu_is_honoured():
    assert check_accelerate_env(MULTI_GPU, "auto") == "auto"
    one_cpu = {k: v for k, v in SIMPLE_CPU.items() if not k.startswith("MASTER_")}  # --cpu --num_processes 1
    assert check_accelerate_env(one_cpu, "auto") == "cpu"
    with pytest.raises(ValueError, match="device: 'cuda'.*--cpu"):
        check_accelerate_env(one_cpu, "cuda")
    with pytest.raises(ValueError, match="only process"):
        check_accelerate_env(SIMPLE_CPU, "auto")


# what train.py does before anything else (parse, then init_distributed under run_cli), without its heavy imports
INIT_ONLY = """
import sys
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.util.cli import run_cli
run_cli(lambda argv: init_distributed().teardown(), sys.argv[1:], finalize=False)
"""


def test_accelerate_launch_cpu_with_two_processes_is_one_error_line(tmp_path):
    """The literal ``accelerate launch --num_processes 2 --cpu``: one process, which would train alone."""
    script = tmp_path / "init_only.py"
    script.write_text(INIT_ONLY)
    proc = subprocess.run(accelerate("--num_processes", "2", "--cpu", str(script)), capture_output=True, text=True,
                          env=isolated_env(tmp_path / "env"), cwd=ROOT, timeout=300)
    assert proc.returncode != 0, proc.stderr[-2000:]  # the script exits 2; accelerate reports it as 1
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "--multi_gpu --num_processes N" in errors[0], proc.stderr[-2000:]
