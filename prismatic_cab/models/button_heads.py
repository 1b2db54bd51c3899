"""Button heads: hidden state -> log-scores over the joint button vocabulary (``actions.buttons``).

Why two: the joint head (VPT, the paper) is one softmax over the 4,321 key combinations, so the
mass of "attack" is split over every combination that holds it and the greedy mode can be "forward"
while P(attack pressed) > 0.5 (issue 18: the testbed policies never take the one-step action that
finishes combat, craft or smelt). The factorised head scores each key group on its own (hotbar,
forward/back, left/right, sprint/sneak, use, drop, attack, jump) plus an inventory bit, and returns
the joint log-probabilities those imply, so the loss, sampling, greedy decoding, the dev pass and
the button-token inputs stay those of the joint vocabulary: its cross-entropy on a joint id is the
sum of the group cross-entropies (the same nats as the joint head's) and sampling a joint id
samples every group independently. Its greedy decode (``button_mode``) is the per-key mode:
inventory if P(inventory) > 1/2, else every group's own argmax -- not the joint argmax, which
would pick inventory at P = 0.05 whenever the groups are uncertain enough that no single
combination reaches 0.05.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from prismatic_cab.actions.buttons import ButtonCodec
from prismatic_cab.conf.model import BUTTON_HEAD_KINDS


class FactorisedButtonHead(nn.Module):
    """Per-group logits + an inventory logit -> (..., num_classes) normalised joint log-probabilities.

    log p(inventory) = log sigmoid(z_inv); a combination c of the groups' options has
    log p(c) = log sigmoid(-z_inv) + sum_g log_softmax(z_g)[c_g]. The inventory class overrides every
    other key (as the codec encodes it), so an inventory target trains only z_inv.
    """

    def __init__(self, hidden_size: int, codec: ButtonCodec) -> None:
        super().__init__()
        self.group_sizes = codec.group_sizes
        self.proj = nn.Linear(hidden_size, sum(self.group_sizes) + 1, bias=False)
        offsets = torch.tensor([0, *self.group_sizes[:-1]]).cumsum(0)
        choices = torch.from_numpy(codec.group_choices(torch.arange(codec.num_combinations).numpy()))
        # (num_combinations, num_groups) column of each combination's option in the concatenated group logits
        self.register_buffer("columns", choices + offsets, persistent=False)

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        logits = self.proj(hidden).float()
        groups, inventory = logits[..., :-1], logits[..., -1:]
        group_logp = torch.cat([g.log_softmax(-1) for g in groups.split(self.group_sizes, -1)], -1)
        combinations = group_logp[..., self.columns].sum(-1) + F.logsigmoid(-inventory)
        return torch.cat([combinations, F.logsigmoid(inventory)], -1)


def build_button_head(kind: str, hidden_size: int, codec: ButtonCodec) -> nn.Module:
    """``model.button_head`` -> its module, output layer not yet initialised (the policy initialises it beside the
    mouse head, in the order every earlier run drew its weights); the joint head stays a bare Linear (the
    checkpoints' key names)."""
    if kind == "joint":
        return nn.Linear(hidden_size, codec.num_classes, bias=False)
    if kind == "factorised":
        return FactorisedButtonHead(hidden_size, codec)
    raise ValueError(f"model.button_head: expected one of {list(BUTTON_HEAD_KINDS)}, got {kind!r}")


def button_output_layer(head: nn.Module) -> nn.Linear:
    """The Linear layer a button head learns through (the one the policy initialises)."""
    if isinstance(head, FactorisedButtonHead):
        return head.proj
    if isinstance(head, nn.Linear):
        return head
    raise TypeError(f"not a button head: {type(head).__name__}")


def button_mode(head: nn.Module, logits: torch.Tensor) -> torch.Tensor:
    """Greedy button ids from a head's ``logits``: the joint argmax (joint head) or the per-key mode (factorised)."""
    if isinstance(head, FactorisedButtonHead):
        inventory = logits.shape[-1] - 1
        per_group = logits[..., :inventory].argmax(-1)  # the combinations' scores differ only by their groups'
        return torch.where(logits[..., inventory] > math.log(0.5), torch.full_like(per_group, inventory), per_group)
    return logits.argmax(-1)
