"""Sharded pretrained load (meta init, fully_shard, each rank reads its rows) against the plain full load.

A random mid-size PaliGemma saved with ``save_pretrained`` (so under transformers' legacy key
names, odd vocabulary so the two ranks' shards are uneven) is loaded on 2 gloo ranks through
``build_sharded_pretrained``: every parameter and buffer must be bit-identical to a plain
single-process ``get_policy`` load, the text head still tied to the embedding, and the first-step
loss the same.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from prismatic_cab.conf import parse_cli
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.synthetic import synthetic_batch
from prismatic_cab.models import get_policy
from prismatic_cab.models.backbone import build_paligemma
from prismatic_cab.models.safetensors_rows import SafetensorsFolder
from prismatic_cab.models.text import ByteTokenizer

ROOT = Path(__file__).parents[1]
MID = {"vision_hidden_size": 64, "vision_num_layers": 2, "vision_num_heads": 2, "vision_intermediate_size": 128,
       "patch_size": 32, "text_hidden_size": 128, "text_num_layers": 2, "text_num_heads": 2, "text_num_kv_heads": 1,
       "text_head_dim": 64, "text_intermediate_size": 256, "text_vocab_size": 1001, "image_token_index": 1000}


def mid_config(pretrained: str, load_weights: bool) -> TrainConfig:
    args = ["--config_path", str(ROOT / "configs" / "cab_paligemma_3b.yaml"), "--model.backbone.pretrained", pretrained,
            "--model.backbone.load_weights", str(load_weights).lower(), "--model.backbone.init_seed", "3"]
    for k, v in MID.items():
        args += [f"--model.backbone.{k}", str(v)]
    return parse_cli(TrainConfig, args)


@pytest.fixture(scope="module")
def mid_checkpoint(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("mid_paligemma")
    build_paligemma(mid_config(str(folder), load_weights=False).model.backbone, "cpu").save_pretrained(folder)
    return folder


def first_loss(policy, cfg) -> float:
    batch = synthetic_batch(cfg.model, ByteTokenizer(), 2, seed=5)
    with torch.no_grad():
        parts = policy.loss(policy(batch), batch)
    return float(parts.total_sum() / policy.target_count(batch))


def _worker(rank: int, world: int, port: int, folder: str, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    from prismatic_cab.training.distributed import init_distributed
    from prismatic_cab.training.fsdp import apply_fsdp
    from prismatic_cab.training.sharded_load import build_sharded_pretrained

    ctx = init_distributed("cpu", "gloo")
    try:
        cfg = mid_config(folder, load_weights=True)
        policy, precision = build_sharded_pretrained(cfg.model, ctx, lambda p: apply_fsdp(p, ctx.mesh, "fp32"))
        tied = policy.vlm.lm_head.weight is policy.decoder.embed_tokens.weight
        local_rows = policy.decoder.embed_tokens.weight.to_local().shape[0]
        params = {n: p.full_tensor() for n, p in policy.named_parameters()}
        buffers = {n: b.clone() for n, b in policy.named_buffers()}
        frozen = sorted(n for n, p in policy.named_parameters() if not p.requires_grad)
        loss = first_loss(policy, cfg)
        if rank == 0:
            torch.save({"params": params, "buffers": buffers, "tied": tied, "loss": loss, "frozen": frozen,
                        "precision": precision, "local_rows": local_rows}, out)
    finally:
        ctx.teardown()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_rank_sharded_load_is_bit_identical_to_the_plain_load(mid_checkpoint, tmp_path):
    assert "language_model.model.embed_tokens.weight" in SafetensorsFolder(mid_checkpoint)  # legacy names on disk
    out = tmp_path / "sharded.pt"
    mp.start_processes(_worker, args=(2, free_port(), str(mid_checkpoint), str(out)), nprocs=2, start_method="spawn")
    got = torch.load(out, weights_only=False)
    cfg = mid_config(str(mid_checkpoint), load_weights=True)
    plain = get_policy(cfg.model)
    assert got["tied"] and plain.vlm.lm_head.weight is plain.decoder.embed_tokens.weight
    assert got["local_rows"] == 501  # rank 0's share of 1001 rows: the shards are uneven
    params, buffers = dict(plain.named_parameters()), dict(plain.named_buffers())
    assert set(got["params"]) == set(params) and set(got["buffers"]) == set(buffers)
    for name, value in params.items():
        assert torch.equal(got["params"][name], value.detach()), name
    for name, value in buffers.items():  # includes rotary inv_freq, embed_scale, position_ids
        assert got["buffers"][name].dtype == value.dtype and torch.equal(got["buffers"][name], value), name
    assert got["frozen"] == sorted(n for n, p in plain.named_parameters() if not p.requires_grad)
    assert got["loss"] == first_loss(plain, cfg)


def test_row_reads_match_the_stored_tensors(mid_checkpoint):
    from safetensors.torch import load_file

    folder, full = SafetensorsFolder(mid_checkpoint), load_file(str(mid_checkpoint / "model.safetensors"))
    for key in ("language_model.model.embed_tokens.weight", "language_model.model.norm.weight"):
        rows = full[key].shape[0]
        assert torch.equal(folder.read_rows(key, 3, rows - 1), full[key][3:rows - 1])
        assert folder.read_rows(key, rows, rows).shape[0] == 0
    with pytest.raises(ValueError, match="outside"):
        folder.read_rows("language_model.model.norm.weight", 0, 10**6)


def test_a_checkpoint_with_other_shapes_is_refused_naming_the_field(mid_checkpoint, monkeypatch):
    from prismatic_cab.training import sharded_load

    cfg = mid_config(str(mid_checkpoint), load_weights=True)
    cfg.model.backbone.text_num_layers = 3

    class OneRank:
        local_rank, device = 0, torch.device("cpu")

    monkeypatch.setattr(sharded_load.dist, "all_reduce", lambda t: t)  # no process group needed for this refusal
    with pytest.raises(ValueError, match="text_num_layers"):
        sharded_load.build_sharded_pretrained(cfg.model, OneRank(), lambda p: "fp32")
