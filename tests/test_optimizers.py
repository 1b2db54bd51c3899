"""Our optimizers against references on one process (torch's AdamW/Adafactor, a dense APOLLO transcription)."""

from __future__ import annotations

import math

import pytest
import torch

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
