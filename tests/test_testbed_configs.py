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


def test_the_testbed_backbone_builds_and_one_training_step_lowers_the_loss_on_its_batch():
    """issue 18's registered ``paligemma-testbed``: 112 px in 14 px patches (64 tokens per frame), a vision tower
    that trains when ``freeze_vision`` is false, the byte tokenizer; one optimizer step on one batch lowers it."""
    import torch

    from prismatic_cab.conf import ModelConfig, PaliGemmaTestbedConfig
    from prismatic_cab.data.synthetic import synthetic_batch
    from prismatic_cab.models import get_text_tokenizer
    from prismatic_cab.models.accounting import image_tokens_per_frame

    cfg = ModelConfig(backbone=PaliGemmaTestbedConfig(), freeze_vision=False)
    assert cfg.backbone.backbone_id == "paligemma-testbed"
    torch.manual_seed(0)
    policy = get_policy(cfg)
    assert image_tokens_per_frame(policy) == (112 // 14) ** 2 == 64
    assert any(p.requires_grad for p in policy.module_groups()["vision_tower"].parameters())
    batch = synthetic_batch(cfg, get_text_tokenizer(cfg), batch_size=2)
    assert tuple(batch.frames.shape[2:4]) == (112, 112)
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
