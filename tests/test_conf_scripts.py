"""The scripts' configs in the package (``conf.scripts``, ``conf.bench``): parsed by ``parse_cli`` as the
scripts parse them, with their refusals naming the field, and defaults that point at files that exist."""

from __future__ import annotations

from pathlib import Path

import pytest

from prismatic_cab.conf.bench import REPO_ROOT, BenchCompileConfig, BenchTrainConfig, GpuCheckConfig, SweepConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.conf.scripts import (
    BuildBankConfig,
    DemoConfig,
    EvalExpertsConfig,
    PlotConfig,
    StudyCliConfig,
)


def test_the_study_cli_keeps_its_three_flags():
    cfg = parse_cli(StudyCliConfig, ["--preset", "smoke", "--out", "runs/s", "--publish", "docs/x.md"])
    assert (cfg.preset, cfg.out, cfg.publish) == ("smoke", "runs/s", "docs/x.md")
    assert parse_cli(StudyCliConfig, ["--preset=full", "--out=runs/f"]).publish == ""
    with pytest.raises(ValueError, match="preset: expected a study preset"):
        parse_cli(StudyCliConfig, ["--out", "runs/s"])
    with pytest.raises(ValueError, match="out: expected a study folder"):
        parse_cli(StudyCliConfig, ["--preset", "smoke"])


def test_run_study_refuses_an_unknown_preset_before_making_its_folder(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_study_cli", REPO_ROOT / "vla_scripts" / "run_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with pytest.raises(ValueError, match=r"preset: expected one of \['smoke'"):
        module.main(["--preset", "nope", "--out", str(tmp_path / "study")])
    assert not (tmp_path / "study").exists()


def test_run_study_refuses_a_bad_lever_ledger_before_making_its_folder(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_study_cli", REPO_ROOT / "vla_scripts" / "run_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ledger = tmp_path / "levers.jsonl"
    ledger.write_text('{"target": "cab/full E1 F1"}\n')
    with pytest.raises(SystemExit, match=r"levers.jsonl:1: missing field 'lever'"):
        module.main(["--preset", "smoke", "--out", str(tmp_path / "study"), "--levers", str(ledger)])
    assert not (tmp_path / "study").exists()


def test_run_study_keeps_the_commit_of_every_earlier_call(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_study_cli", REPO_ROOT / "vla_scripts" / "run_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    path = tmp_path / "study_config.json"
    legacy = {"git_commit": "80b3667", "command": "python vla_scripts/run_study.py --preset full"}
    assert module.earlier_invocations(legacy, path) == [{**legacy, "started_at": None}]   # a file from before the list
    calls = [{"git_commit": "a", "command": "c", "started_at": "t0"}, {"git_commit": "b", "command": "c",
                                                                       "started_at": "t1"}]
    assert module.earlier_invocations({**legacy, "invocations": calls}, path) == calls
    with pytest.raises(SystemExit, match="study_config.json: expected 'invocations'"):
        module.earlier_invocations({"preset": {}}, path)


def test_build_bank_refusals_name_the_field():
    assert parse_cli(BuildBankConfig, ["--out", "b"]).behaviour == ["expert:0.0", "expert:0.3", "expert:0.6"]
    with pytest.raises(ValueError, match="split"):
        parse_cli(BuildBankConfig, ["--out", "b", "--split", "train"])
    with pytest.raises(ValueError, match="seal: expected false with --index_recordings true"):
        parse_cli(BuildBankConfig, ["--out", "b", "--seal", "true", "--index_recordings", "true"])


def test_plot_and_sweep_and_bench_refusals_name_the_field():
    with pytest.raises(ValueError, match="out: expected a PNG path"):
        PlotConfig(run_dirs=["a", "b"])
    with pytest.raises(ValueError, match="models"):
        SweepConfig(out="s", data={"v": "a"}, data_112={"v": "b"}, dev_shards="d", dev_shards_112="e",
                    models=["huge"])
    with pytest.raises(ValueError, match="size: expected one of"):
        BenchTrainConfig(size="huge")
    for modes in (["blocks", "eager"], ["eager", "eager"], ["eager", "fused"], []):  # eager first: the ratios' base
        with pytest.raises(ValueError, match="modes: expected distinct modes"):
            BenchCompileConfig(modes=modes)


def test_bench_compile_modes_compile_what_they_name():
    """``blocks`` = the FSDP units (vision tower, each decoder layer) and nothing else, ``policy`` = the root; in
    place, so the parameter names (checkpoints, exports) do not change. Nothing is compiled until a call."""
    import importlib.util

    from prismatic_cab.conf.training import TrainConfig
    from prismatic_cab.models import get_policy

    spec = importlib.util.spec_from_file_location("bench_compile", REPO_ROOT / "vla_scripts" / "bench_compile.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    model = parse_cli(TrainConfig, ["--config_path", str(REPO_ROOT / "configs" / "cab_tiny.yaml")]).model
    for mode in ("eager", "blocks", "policy"):
        policy = get_policy(model)
        names = list(policy.state_dict())
        bench.compile_in_place(policy, mode)
        assert list(policy.state_dict()) == names
        compiled = [m for m in policy.modules() if m._compiled_call_impl is not None]
        expected = {"eager": [], "blocks": [policy.vision_tower, *policy.decoder.layers], "policy": [policy]}[mode]
        assert len(compiled) == len(expected) and all(any(m is e for e in expected) for m in compiled), mode


def test_default_paths_are_the_repositorys_configs():
    for path in (BenchTrainConfig().model_config, DemoConfig().model_config, GpuCheckConfig().memory_config):
        assert Path(path).is_file() and Path(path).parent == REPO_ROOT / "configs"


def test_eval_experts_defaults_to_every_testbed_task_and_composite():
    from prismatic_cab.sim import COMPOSITES, TASKS

    cfg = EvalExpertsConfig()
    assert cfg.tasks == list(TASKS) and cfg.composites == [">".join(k) for k in COMPOSITES]
