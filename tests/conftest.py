"""Shared fixtures: tiny seeded policies and batches built in code (no weights, no network)."""

from __future__ import annotations

import pytest
import torch

from prismatic_cab.conf import (
    BinaryCompletionConfig,
    BPTCompletionConfig,
    HazardCompletionConfig,
    ModelConfig,
    ProgressCompletionConfig,
    SignedDistanceCompletionConfig,
)
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import PolicyBatch, get_policy
from prismatic_cab.models.text import ByteTokenizer

COMPLETIONS = {
    "how-on": lambda: BPTCompletionConfig(how_on=True),
    "how-off": lambda: BPTCompletionConfig(how_on=False),
    "binary": BinaryCompletionConfig,
    "hazard": HazardCompletionConfig,
    "progress": ProgressCompletionConfig,
    "signed-distance": SignedDistanceCompletionConfig,
}


def tiny_config(completion: str = "how-on", **overrides) -> ModelConfig:
    return ModelConfig(completion=COMPLETIONS[completion](), **overrides)


def make_batch(cfg: ModelConfig, batch_size: int = 2, seed: int = 0, t_star: int = 3,
               instructions: tuple[str, ...] = ("Mine an oak log.", "Craft a crafting table.")) -> PolicyBatch:
    """Random frames/actions with event-derived BPT labels around ``t_star``."""
    return synthetic_batch(cfg, ByteTokenizer(), batch_size, seed, t_star, instructions)


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models on 2 shared cores: one intra-op thread is several times faster than two under load."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def policies():
    """One tiny policy per completion variant, built once per test module."""
    torch.manual_seed(0)
    return {name: get_policy(tiny_config(name)).eval() for name in COMPLETIONS}


@pytest.fixture(scope="session")
def demo_shards(tmp_path_factory):
    """A small shard folder built from synthetic VPT-format recordings (shared by the training tests)."""
    from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
    from prismatic_cab.data.shards.builder import build_shards
    from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording

    root = tmp_path_factory.mktemp("demo_recordings")
    for i in range(4):
        write_synthetic_recording(root, SyntheticSpec(
            f"v7/demo-s{i}-20220103-09000{i}", num_lines=70, seed=i,
            increments={"minecraft.mine_block:minecraft.oak_log": [30 + i]}))
    out = tmp_path_factory.mktemp("demo_shards")
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0.0,
                                   test_fraction=0.0, crop=CropConfig(pre_event=20, post_buffer=4)), progress=False)
    return out


@pytest.fixture(scope="session")
def dev_shards(tmp_path_factory):
    """A held-out shard folder (other recordings, other event times) for the trainer's dev pass."""
    from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
    from prismatic_cab.data.shards.builder import build_shards
    from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording

    root = tmp_path_factory.mktemp("dev_recordings")
    for i in range(2):
        write_synthetic_recording(root, SyntheticSpec(
            f"v7/dev-s{i}-20220104-09000{i}", num_lines=70, seed=100 + i,
            increments={"minecraft.mine_block:minecraft.oak_log": [35 + 3 * i]}))
    out = tmp_path_factory.mktemp("dev_shards")
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0.0,
                                   test_fraction=0.0, crop=CropConfig(pre_event=20, post_buffer=4)), progress=False)
    return out


@pytest.fixture(scope="session")
def reference_run(demo_shards, tmp_path_factory):
    """An uninterrupted 2-rank run of 4 steps with checkpoints at steps 2 and 4 (test_training's resume tests, and
    the plain side of test_dev_pass's 2-rank comparison): one torchrun for the session."""
    from test_training import base_args, torchrun

    run = tmp_path_factory.mktemp("reference")
    torchrun(2, base_args(demo_shards, run))
    return run
