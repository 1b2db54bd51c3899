"""Configs: every YAML parses and builds, overrides work, bad values name their field."""

from __future__ import annotations

from pathlib import Path

import pytest

from prismatic_cab.conf import ExperimentConfig, load_experiment_config, parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.models import get_policy

CONFIGS = sorted((Path(__file__).parents[1] / "configs").glob("*.yaml"))
EXPECTED_HEADS = {"cab": "bpt", "binary": "binary", "hazard": "hazard", "progress": "progress",
                  "signed_distance": "signed-distance"}


def test_the_required_configs_exist():
    names = {p.stem for p in CONFIGS}
    assert {"cab_paligemma_3b", "cab_tiny", "cab_tiny_how_off", "baseline_binary_tiny", "baseline_hazard_tiny",
            "baseline_progress_tiny", "baseline_signed_distance_tiny"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_config_parses_to_its_variant(path):
    cfg = load_experiment_config(TrainConfig, path)
    kind = next(v for k, v in EXPECTED_HEADS.items() if k in path.stem)
    assert cfg.model.completion.head_id == kind
    assert cfg.model.backbone.backbone_id == ("paligemma-tiny" if "tiny" in path.stem else "paligemma-3b-pt-224")
    if kind == "bpt":
        assert cfg.model.completion.how_on == ("how_off" not in path.stem)
    assert cfg.model.num_frames == 4 and cfg.model.chunk_len == 6
    if "paligemma_3b" in path.stem:  # the paper's recipe
        assert (cfg.optimizer.lr, cfg.optimizer.weight_decay, cfg.global_batch_size) == (2e-5, 0.1, 128)
        assert (cfg.optimizer.warmup_ratio, cfg.optimizer.max_grad_norm) == (0.03, 1.0)


@pytest.mark.parametrize("path", [p for p in CONFIGS if "tiny" in p.stem], ids=lambda p: p.stem)
def test_tiny_configs_build(path):
    cfg = load_experiment_config(ExperimentConfig, path)
    policy = get_policy(cfg.model)
    assert policy.suffix_embed.conditions_on_bpt == cfg.model.completion.conditions_actions


def test_dotted_overrides_and_defaults():
    cfg = parse_cli(ExperimentConfig, ["--config_path", str(CONFIGS[0].parent / "cab_tiny.yaml"),
                                       "--model.completion.K", "40", "--model.chunk_len", "3", "--seed", "1"])
    assert (cfg.model.completion.K, cfg.model.chunk_len, cfg.seed) == (40, 3, 1)
    assert parse_cli(ExperimentConfig, []).model.backbone.backbone_id == "paligemma-tiny"
    off = parse_cli(ExperimentConfig, ["--model.completion.how_on", "false"])
    assert not off.model.completion.conditions_actions


@pytest.mark.parametrize("args, field", [
    (["--model.num_frames", "0"], "model.num_frames"),
    (["--model.frame_spacing", "0"], "model.frame_spacing"),
    (["--model.completion.K", "1"], "model.completion.K"),
    (["--model.backbone.attn_implementation", "flash_attention_2"], "model.backbone.attn_implementation"),
    (["--model.backbone.patch_size", "30"], "model.backbone.patch_size"),
    (["--model.actions.camera_binsize", "3"], "model.actions.camera_binsize"),
    (["--model.completion.type", "progress", "--model.completion.horizon", "0"], "model.completion.horizon"),
    (["--model.camera_target_sigma", "-1"], "model.camera_target_sigma"),
    (["--model.camera_target_sigma", "nan"], "model.camera_target_sigma"),
])
def test_bad_values_name_the_field(args, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        parse_cli(ExperimentConfig, args)


@pytest.mark.parametrize("args, allowed", [
    (["--model.backbone.type", "llama"], ["paligemma-3b-pt-224", "paligemma-testbed", "paligemma-tiny",
                                          "paligemma-tiny-wide"]),
    (["--model.completion.type", "oracle"], ["bpt", "binary", "hazard", "progress", "signed-distance"]),
])
def test_unknown_ids_list_the_allowed_ones(args, allowed):
    with pytest.raises(ValueError, match=rf"command line: {args[0]}: expected one of") as err:
        parse_cli(ExperimentConfig, args)
    assert all(a in str(err.value) for a in allowed) and "\n" not in str(err.value)


def test_errors_name_the_config_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  num_frames: -1\n")
    with pytest.raises(ValueError, match="bad.yaml.*model.num_frames"):
        load_experiment_config(ExperimentConfig, bad)
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_experiment_config(ExperimentConfig, tmp_path / "missing.yaml")


@pytest.mark.parametrize("text, message", [
    ("", r"empty\.yaml: empty config file"),
    ("# only a comment\n", r"empty\.yaml: empty config file"),
    ("- a\n- b\n", r"empty\.yaml: expected a YAML mapping of fields at the top level, got a list"),
    ("model: [1\n", r"empty\.yaml:2:1: invalid YAML"),
    ("model:\n  backbone:\n    type: paligema-tiny\n",
     r"empty\.yaml: model\.backbone\.type: expected one of \['paligemma-3b-pt-224', 'paligemma-testbed', "
     r"'paligemma-tiny', 'paligemma-tiny-wide'\], got 'paligema-tiny'"),
    ("optimizer:\n  type: adam\n", r"optimizer\.type: expected one of \['adafactor', 'adamw', 'apollo'"),
])
def test_bad_yaml_files_are_one_line_naming_the_file_and_field(tmp_path, text, message):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        load_experiment_config(TrainConfig, path)
    assert "\n" not in str(err.value)


def test_each_meaning_of_k_is_its_own_field():
    bpt = parse_cli(ExperimentConfig, ["--model.completion.K", "30"]).model.completion
    assert bpt.bpt_label_window == 30
    progress = load_experiment_config(ExperimentConfig, CONFIGS[0].parent / "baseline_progress_tiny.yaml")
    assert progress.model.completion.score_radius == 20 and progress.model.completion.bpt_label_window is None
    assert not hasattr(progress.model.completion, "K")
    with pytest.raises(ValueError, match=r"model\.completion\.score_radius"):
        parse_cli(ExperimentConfig, ["--model.completion.type", "signed-distance", "--model.completion.score_radius",
                                     "0"])
