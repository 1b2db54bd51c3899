"""Parameter groups: which parameters decay, and which ones APOLLO projects.

No weight decay on norms, biases, embeddings and other vectors. APOLLO projects the 2-D
attention and MLP weights of the decoder blocks; everything else it updates with AdamW.
"""

from __future__ import annotations

from torch import nn

_PROJECTED_PARTS = (".self_attn.", ".mlp.")


def is_no_decay(name: str, param) -> bool:
    return param.ndim < 2 or "norm" in name or name.endswith(".bias") or "embed" in name


def is_projected(name: str, param) -> bool:
    return param.ndim == 2 and ".layers." in name and any(part in name for part in _PROJECTED_PARTS)


def named_trainable(model: nn.Module) -> list[tuple[str, nn.Parameter]]:
    return [(n, p) for n, p in model.named_parameters() if p.requires_grad]


def parameter_groups(model: nn.Module, weight_decay: float, projected_rank=None) -> list[dict]:
    """Groups for our optimizers. ``projected_rank(shape) -> int`` marks APOLLO's projected group."""
    decay, no_decay, projected = [], [], []
    for name, p in named_trainable(model):
        if projected_rank is not None and is_projected(name, p):
            projected.append((name, p))
        elif is_no_decay(name, p):
            no_decay.append((name, p))
        else:
            decay.append((name, p))
    groups = [{"params": [p for _, p in decay], "names": [n for n, _ in decay], "weight_decay": weight_decay},
              {"params": [p for _, p in no_decay], "names": [n for n, _ in no_decay], "weight_decay": 0.0}]
    # one group per projected matrix so each carries its own rank
    for name, p in projected:
        groups.append({"params": [p], "names": [name], "weight_decay": weight_decay,
                       "rank": projected_rank(tuple(p.shape))})
    return [g for g in groups if g["params"]]
