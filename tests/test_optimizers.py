"""Our optimizers against references on one process (torch's AdamW/Adafactor, a dense APOLLO transcription),
and on 2 gloo ranks with DTensor (FSDP2-style dim-0) shards against one process, uneven shapes included."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.distributed.device_mesh import init_device_mesh
from torch.distributed.tensor import Shard, distribute_tensor

from prismatic_cab.training.optim.adafactor import Adafactor
from prismatic_cab.training.optim.adamw import AdamW
from prismatic_cab.training.optim.apollo import Apollo, projection
from prismatic_cab.training.optim.groups import is_no_decay, is_projected, parameter_groups
from prismatic_cab.training.optim.schedule import WarmupCosine


def run(opt_factory, shapes, steps=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    params = [torch.nn.Parameter(torch.randn(s, generator=g)) for s in shapes]
    opt = opt_factory(params)
    for _ in range(steps):
        for p in params:
            p.grad = torch.randn(p.shape, generator=g)
        opt.step()
    return params


@pytest.mark.parametrize("ours, ref", [
    (lambda ps: AdamW(ps, lr=1e-2, weight_decay=0.1), lambda ps: torch.optim.AdamW(ps, lr=1e-2, weight_decay=0.1)),
    (lambda ps: Adafactor(ps, lr=1e-2, weight_decay=0.1), lambda ps: torch.optim.Adafactor(ps, lr=1e-2,
                                                                                           weight_decay=0.1)),
])
def test_matches_torch_reference(ours, ref):
    shapes = [(12, 5), (4, 9), (7,)]
    for a, b in zip(run(ours, shapes), run(ref, shapes)):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)


def dense_apollo(shapes, rank, scale_type, scale, steps=6, seed=0, lr=1e-2, betas=(0.9, 0.999), eps=1e-6, wd=0.1):
    """APOLLO as written in the paper / apollo-torch, on full matrices (the single-process reference)."""
    g = torch.Generator().manual_seed(seed)
    params = [torch.randn(s, generator=g) for s in shapes]
    state = [dict(m=None, v=None, prev=None) for _ in shapes]
    for t in range(1, steps + 1):
        for i, p in enumerate(params):
            grad = torch.randn(p.shape, generator=g)
            rows, cols = p.shape
            tall = rows >= cols
            proj = projection(0, f"w{i}", (t - 1) // 200, (rank, cols) if tall else (rows, rank), rank, "cpu",
                              torch.float32)
            low = grad @ proj.t() if tall else proj.t() @ grad
            st = state[i]
            st["m"] = low * (1 - betas[0]) if st["m"] is None else st["m"] * betas[0] + low * (1 - betas[0])
            st["v"] = low**2 * (1 - betas[1]) if st["v"] is None else st["v"] * betas[1] + low**2 * (1 - betas[1])
            normed = st["m"] / (st["v"].sqrt() + eps)
            if scale_type == "channel":
                dim = 0 if rows < cols else 1
                factor = normed.norm(dim=dim) / (low.norm(dim=dim) + 1e-8)
                factor = factor.unsqueeze(1) if dim == 1 else factor
            else:
                factor = normed.norm() / (low.norm() + 1e-8)
            scaled = grad * factor
            norm = scaled.norm()
            if st["prev"] is not None:
                limiter = max(norm / (st["prev"] + 1e-8), 1.01) / 1.01
                scaled, norm = scaled / limiter, norm / limiter
            st["prev"] = norm
            step_size = lr * math.sqrt(1 - betas[1] ** t) / (1 - betas[0] ** t)
            p.add_(scaled * math.sqrt(scale), alpha=-step_size)
            p.add_(p, alpha=-lr * wd)
    return params


@pytest.mark.parametrize("scale_type, scale, rank", [("channel", 1.0, 2), ("tensor", 128.0, 1)])
def test_apollo_matches_the_dense_algorithm(scale_type, scale, rank):
    shapes = [(12, 5), (4, 9)]  # one tall (projects columns), one wide (projects rows)

    def ours(ps):
        groups = [{"params": [p], "names": [f"w{i}"], "rank": rank} for i, p in enumerate(ps)]
        return Apollo(groups, lr=1e-2, weight_decay=0.1, scale_type=scale_type, scale=scale)

    for a, b in zip(run(ours, shapes), dense_apollo(shapes, rank, scale_type, scale)):
        torch.testing.assert_close(a.detach(), b, rtol=1e-5, atol=1e-6)


def test_optimizer_state_is_tensors_and_ints_and_created_lazily():
    params = [torch.nn.Parameter(torch.randn(8, 4))]
    opt = Apollo([{"params": params, "names": ["w"], "rank": 2}], lr=1e-2)
    assert not opt.state  # nothing before the first step (DCP's init relies on it)
    params[0].grad = torch.randn(8, 4)
    opt.step()
    for value in opt.state[params[0]].values():
        assert isinstance(value, (torch.Tensor, int))


def test_parameter_groups(policies):
    policy = policies["how-on"]
    names = {n for n, p in policy.named_parameters() if p.requires_grad}
    groups = parameter_groups(policy, 0.1, projected_rank=lambda s: 2)
    no_decay = {n for g in groups if g["weight_decay"] == 0.0 for n in g["names"]}
    projected = {n for g in groups if g.get("rank") for n in g["names"]}
    assert {n for g in groups for n in g["names"]} == names
    assert all("norm" in n or "embed" in n or n.endswith(("bias", ".start")) for n in no_decay)
    assert any(n.endswith("suffix_embed.button.weight") for n in no_decay)
    assert projected and all(".layers." in n and (".self_attn." in n or ".mlp." in n) for n in projected)
    assert not any("vision_tower" in n or "embed_tokens" in n for g in groups for n in g["names"])
    assert is_no_decay("x.input_layernorm.weight", torch.zeros(3)) and is_projected(
        "vlm.model.language_model.layers.0.mlp.up_proj.weight", torch.zeros(2, 2))


def test_warmup_cosine_schedule_resumes_exactly():
    opt = AdamW([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    sched = WarmupCosine(opt, 1.0, total_steps=100, warmup_ratio=0.03)
    lrs = []
    for _ in range(100):
        lrs.append(opt.param_groups[0]["lr"])
        sched.step()
    assert lrs[0] == pytest.approx(1 / 3) and lrs[2] == pytest.approx(1.0) and lrs[-1] < 1e-3
    other = WarmupCosine(AdamW([torch.nn.Parameter(torch.zeros(1))], lr=1.0), 1.0, total_steps=100)
    state = {**sched.state_dict(), "step_count": 50}
    other.load_state_dict(state)
    assert other.lr == pytest.approx(lrs[50])


def test_apollo_non_projected_parameters_take_torch_adamw_steps():
    shapes = [(12, 5), (7,)]

    def ours(ps):
        return Apollo([{"params": ps, "names": ["a", "b"]}], lr=1e-2, weight_decay=0.1, eps=1e-8)

    for a, b in zip(run(ours, shapes), run(lambda ps: torch.optim.AdamW(ps, lr=1e-2, weight_decay=0.1), shapes)):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)


# tall, wide, uneven rows and columns over 2 ranks, a 1-row wide matrix (rank 1 holds no rows), a vector
SHARD_SHAPES = [(12, 5), (4, 9), (5, 9), (9, 3), (1, 8), (7,)]


def sharded_factories():
    def apollo(scale_type, scale, rank):
        def make(ps):
            groups = [{"params": [p], "names": [f"w{i}"], "rank": rank} for i, p in enumerate(ps) if p.dim() == 2]
            groups.append({"params": [p for p in ps if p.dim() != 2], "names": ["v"]})
            return Apollo(groups, lr=1e-2, weight_decay=0.1, scale_type=scale_type, scale=scale)
        return make
    return {"adamw": lambda ps: AdamW(ps, lr=1e-2, weight_decay=0.1),
            "adafactor": lambda ps: Adafactor(ps, lr=1e-2, weight_decay=0.1),
            "apollo": apollo("channel", 1.0, 2), "apollo-mini": apollo("tensor", 128.0, 1)}


def run_sharded(opt_factory, mesh, steps=4, seed=0):
    """Like ``run`` but on DTensor parameters sharded on dim 0 over ``mesh`` (every rank draws the same values)."""
    g = torch.Generator().manual_seed(seed)
    params = [torch.nn.Parameter(distribute_tensor(torch.randn(s, generator=g), mesh, [Shard(0)]))
              for s in SHARD_SHAPES]
    opt = opt_factory(params)
    for _ in range(steps):
        for p in params:
            p.grad = distribute_tensor(torch.randn(p.shape, generator=g), mesh, [Shard(0)])
        opt.step()
    return params, opt


def _sharded_worker(rank, world, store_path, out_path):
    dist.init_process_group("gloo", store=dist.FileStore(store_path, world), rank=rank, world_size=world)
    try:
        mesh = init_device_mesh("cpu", (world,))
        results, wide_state = {}, {}
        for name, factory in sharded_factories().items():
            params, opt = run_sharded(factory, mesh)
            results[name] = [p.full_tensor() for p in params]
            if name.startswith("apollo"):  # the r x n moments of the wide (4, 9) matrix
                m = opt.state[params[1]]["exp_avg"]
                wide_state[name] = (tuple(m.shape), tuple(m.to_local().shape), tuple(m.placements))
        if rank == 0:
            torch.save({"results": results, "wide_state": wide_state}, out_path)
    finally:
        dist.destroy_process_group()


def test_two_ranks_on_dtensor_shards_match_one_process(tmp_path):
    out = tmp_path / "sharded.pt"
    mp.start_processes(_sharded_worker, args=(2, str(tmp_path / "store"), str(out)), nprocs=2, start_method="spawn")
    got = torch.load(out, weights_only=False)
    for name, factory in sharded_factories().items():
        g = torch.Generator().manual_seed(0)
        params = [torch.nn.Parameter(torch.randn(s, generator=g)) for s in SHARD_SHAPES]
        opt = factory(params)
        for _ in range(4):
            for p in params:
                p.grad = torch.randn(p.shape, generator=g)
            opt.step()
        for shape, a, b in zip(SHARD_SHAPES, got["results"][name], params):
            torch.testing.assert_close(a, b.detach(), rtol=1e-5, atol=1e-6, msg=f"{name} {shape}")
    for name, (global_shape, local_shape, placements) in got["wide_state"].items():
        assert global_shape == (2 if name == "apollo" else 1, 9), name
        assert local_shape == (global_shape[0], 5) and placements == (Shard(1),), (name, local_shape, placements)


def test_apollo_state_shards_on_the_3b_plan():
    """Issue 12 section 3: APOLLO's per-rank share of its state is <= 0.52 on 2 ranks (0.65 when wide moments were
    replicated)."""
    from prismatic_cab.conf import parse_cli
    from prismatic_cab.conf.training import TrainConfig
    from prismatic_cab.models import get_policy
    from prismatic_cab.training.memory_plan import memory_plan

    root = Path(__file__).parents[1]
    for optimizer in ("apollo", "apollo-mini"):
        cfg = parse_cli(TrainConfig, ["--config_path", str(root / "configs" / "cab_paligemma_3b.yaml"),
                                      "--optimizer.type", optimizer])
        plan = memory_plan(get_policy(cfg.model, device="meta"), cfg.optimizer, world_size=2)
        assert plan["per_rank"]["optimizer_state"] / plan["optimizer_state_total"] <= 0.52, optimizer
