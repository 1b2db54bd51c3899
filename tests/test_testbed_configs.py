"""The testbed study's six Table-1 configs (configs/testbed/): they parse, build, and differ only in the head.

Why: issue 11 compares six completion methods; the comparison is only fair if data, steps, seed,
backbone and optimizer are identical, so any other difference between the files is a test failure.
"""

from __future__ import annotations

from pathlib import Path

import draccus
import pytest

from prismatic_cab.conf import load_experiment_config
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.models import get_policy

TESTBED = Path(__file__).parents[1] / "configs" / "testbed"
#: file stem -> (head id, how_on or None for the scalar baselines)
METHODS = {"binary": ("binary", None), "hazard": ("hazard", None), "progress": ("progress", None),
           "signed_distance": ("signed-distance", None), "cab_when": ("bpt", False), "cab": ("bpt", True)}


def _load(stem: str) -> TrainConfig:
    return load_experiment_config(TrainConfig, TESTBED / f"{stem}.yaml")


def test_exactly_the_six_methods():
    assert {p.stem for p in TESTBED.glob("*.yaml")} == set(METHODS)


def test_the_six_differ_only_in_model_completion():
    encoded = {}
    for stem, (head, how_on) in METHODS.items():
        cfg = _load(stem)
        assert cfg.model.completion.head_id == head, stem
        if how_on is not None:
            assert cfg.model.completion.how_on is how_on, stem
        assert cfg.model.completion.conditions_actions is bool(how_on), stem
        full = draccus.encode(cfg)
        completion = full["model"].pop("completion")
        encoded[stem] = (full, completion)
    rest = [full for full, _ in encoded.values()]
    assert all(r == rest[0] for r in rest[1:]), "testbed configs differ outside model.completion"
    completions = [c for _, c in encoded.values()]
    assert len({repr(c) for c in completions}) == len(METHODS), "two testbed configs have the same head"
    assert rest[0]["model"]["backbone"]["type"] == "paligemma-tiny"


@pytest.mark.parametrize("stem", ["binary", "cab_when", "cab"])
def test_they_build(stem):
    cfg = _load(stem)
    policy = get_policy(cfg.model, device="meta")
    assert policy.suffix_embed.conditions_on_bpt == cfg.model.completion.conditions_actions


@pytest.mark.parametrize("backbone_id, frame, width",
                         [("paligemma-testbed", 112, 128), ("paligemma-tiny-wide", 224, 128)])
def test_the_testbed_backbones_build_and_one_training_step_lowers_the_loss_on_its_batch(backbone_id, frame, width):
    """issue 18's registered testbed backbones: ``paligemma-testbed`` (112 px in 14 px patches, 64 tokens per frame)
    and ``paligemma-tiny-wide`` (the tiny model's 224 px / 32 px patches at twice its width), each a vision tower
    that trains when ``freeze_vision`` is false and the byte tokenizer; one optimizer step on one batch lowers it."""
    import torch

    from prismatic_cab.conf import BackboneConfig, ModelConfig
    from prismatic_cab.data.synthetic import synthetic_batch
    from prismatic_cab.models import get_text_tokenizer
    from prismatic_cab.models.accounting import image_tokens_per_frame

    cfg = ModelConfig(backbone=BackboneConfig.get_choice_class(backbone_id)(), freeze_vision=False)
    assert cfg.backbone.backbone_id == backbone_id and cfg.backbone.text_hidden_size == width
    torch.manual_seed(0)
    policy = get_policy(cfg)
    patch = cfg.backbone.patch_size
    assert image_tokens_per_frame(policy) == (frame // patch) ** 2
    assert policy.mouse_head.in_features == width
    assert any(p.requires_grad for p in policy.module_groups()["vision_tower"].parameters())
    batch = synthetic_batch(cfg, get_text_tokenizer(cfg), batch_size=2)
    assert tuple(batch.frames.shape[2:4]) == (frame, frame)
    params = [p for p in policy.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=1e-3)
    losses = []
    for _ in range(2):
        parts = policy.loss(policy(batch), batch)
        loss = parts.total_sum() / parts.total_count()
        losses.append(float(loss))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert losses[1] < losses[0]


def test_the_wide_backbone_is_one_override_of_the_testbed_configs():
    """The study selects the backbone by ``--model.backbone.type paligemma-tiny-wide`` on the tiny configs: the
    override gives the wide shapes and keeps the file's init seed (a silent fallback to the tiny widths would
    sweep the tiny model twice)."""
    from prismatic_cab.conf import parse_cli

    cfg = parse_cli(TrainConfig, ["--config_path", str(TESTBED / "cab_when.yaml"),
                                  "--model.backbone.type", "paligemma-tiny-wide"])
    b = cfg.model.backbone
    assert b.backbone_id == "paligemma-tiny-wide" and (b.vision_hidden_size, b.text_hidden_size) == (64, 128)
    assert (b.image_size, b.patch_size, b.init_seed) == (224, 32, 0)
    policy = get_policy(cfg.model, device="meta")
    assert policy.mouse_head.in_features == 128
