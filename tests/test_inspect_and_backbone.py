"""inspect_model on the meta device (real 3B counts, no download) and the pretrained-loading path."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from prismatic_cab.conf import PaliGemma3BConfig, load_experiment_config
from prismatic_cab.models import get_policy
from prismatic_cab.models.backbone import build_paligemma, paligemma_hf_config

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "vla_scripts"))
from inspect_model import InspectConfig, inspect  # noqa: E402

PALIGEMMA_3B_PARAMS = 2_923_466_480  # PaliGemmaForConditionalGeneration(paligemma-3b-pt-224), tied head counted once


def new_params(hidden: int, bpt: int, conditions: bool) -> int:
    embeddings = hidden * (1 + 4321 + 441 + (bpt if conditions else 1))
    completion = hidden * bpt if bpt > 1 else hidden + 1
    return embeddings + completion + hidden * (4321 + 441)


@pytest.mark.parametrize("name, bpt, conditions", [
    ("cab_paligemma_3b", 20, True), ("cab_paligemma_3b_how_off", 20, False),
    ("baseline_binary_paligemma_3b", 1, False), ("baseline_signed_distance_paligemma_3b", 1, False),
])
def test_3b_counts_on_meta(name, bpt, conditions):
    report = inspect(load_experiment_config(InspectConfig, ROOT / "configs" / f"{name}.yaml"))
    params = report["params"]
    assert params["total"] == PALIGEMMA_3B_PARAMS + new_params(2048, bpt, conditions)
    by = params["by_module"]
    assert params["frozen"] == by["vision_tower"] + by["text_embedding"]
    assert by["text_embedding"] == 257216 * 2048 and by["projector"] == 1152 * 2048 + 2048
    assert params["trainable"] + params["frozen"] == params["total"] == sum(by.values())
    assert report["vocab"] == {"bpt": 20 if bpt == 20 else 0, "button": 4321, "mouse": 441, "text": 257216}
    seq = report["sequence"]
    assert seq["image_tokens"] == 4 * 256 and seq["suffix_tokens_train"] == 1 + 3 * 6


def test_inspect_cli_prints_json_last():
    proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "inspect_model.py"), "--config_path",
                           str(ROOT / "configs" / "cab_tiny.yaml")], capture_output=True, text=True, check=True)
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["params"]["total"] > report["params"]["trainable"] > 0
    bad = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "inspect_model.py"), "--model.num_frames", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "model.num_frames" in bad.stderr


def tiny_shaped_3b_config(path: Path, **overrides) -> PaliGemma3BConfig:
    fields = dict(pretrained=str(path), image_size=224, patch_size=32, vision_hidden_size=32, vision_num_layers=1,
                  vision_num_heads=2, vision_intermediate_size=64, text_hidden_size=64, text_num_layers=2,
                  text_num_heads=2, text_num_kv_heads=1, text_head_dim=32, text_intermediate_size=128,
                  text_vocab_size=300, image_token_index=299)
    fields.update(overrides)
    return PaliGemma3BConfig(**fields)


def test_pretrained_checkpoint_loads_from_a_local_folder(tmp_path):
    cfg = tiny_shaped_3b_config(tmp_path, load_weights=False)
    source = build_paligemma(cfg)
    source.save_pretrained(tmp_path)
    loaded = build_paligemma(tiny_shaped_3b_config(tmp_path))
    a, b = source.state_dict(), loaded.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not loaded.model.vision_tower.embeddings.patch_embedding.weight.requires_grad
    with pytest.raises(ValueError, match="text_num_layers"):
        build_paligemma(tiny_shaped_3b_config(tmp_path, text_num_layers=3))


def test_meta_build_allocates_nothing():
    cfg = load_experiment_config(InspectConfig, ROOT / "configs" / "cab_paligemma_3b.yaml")
    policy = get_policy(cfg.model, device="meta")
    assert all(p.is_meta for p in policy.parameters())
    hf = paligemma_hf_config(cfg.model.backbone)
    assert hf.text_config.num_image_tokens == 256 and hf.vision_config.intermediate_size == 4304


def test_memory_plan_comes_from_the_optimizers_own_state():
    path = ROOT / "configs" / "cab_paligemma_3b.yaml"

    def plan(opt, world):
        cfg = load_experiment_config(InspectConfig, path, ["--optimizer.type", opt, "--world_size", str(world)])
        return inspect(cfg)

    adamw1, adamw2 = plan("adamw", 1), plan("adamw", 2)
    trainable = adamw1["params"]["trainable"]
    assert adamw1["memory"]["optimizer_state_total"] == 2 * 4 * trainable  # two fp32 moments
    assert adamw1["memory"]["per_rank"]["optimizer_state"] == 2 * 4 * trainable
    per_rank = adamw2["memory"]["per_rank"]
    assert 0.5 <= per_rank["optimizer_state"] / (8 * trainable) <= 0.5 + 1e-3  # sharded in two
    assert per_rank["grads"] == per_rank["optimizer_state"] // 2
    policy = get_policy(load_experiment_config(InspectConfig, path).model, device="meta")
    expected = sum(4 * (p.shape[0] + p.shape[1]) if p.dim() == 2 else 4 * p.numel()
                   for p in policy.parameters() if p.requires_grad)
    assert plan("adafactor", 1)["memory"]["optimizer_state_total"] == expected  # factored statistics
    apollo, mini = plan("apollo", 2)["memory"], plan("apollo-mini", 2)["memory"]
    assert mini["optimizer_state_total"] < apollo["optimizer_state_total"] < adamw1["memory"]["optimizer_state_total"]
    for m in (apollo, mini):
        assert set(m["per_rank"]) >= {"params", "grads", "optimizer_state", "activations"}
