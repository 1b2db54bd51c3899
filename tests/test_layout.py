"""Suffix layout tables and the prefix-LM mask."""

from __future__ import annotations

import torch

from prismatic_cab.models.attention import prefix_lm_allowed
from prismatic_cab.models.layout import Readout, Segment, SuffixLayout


def test_suffix_order_and_readouts():
    layout = SuffixLayout.build(3)
    S, P, B, M = Segment.START, Segment.PHASE, Segment.BUTTON, Segment.MOUSE
    assert layout.segments.tolist() == [S, P, B, M, P, B, M, P, B, M]
    assert layout.steps.tolist() == [-1, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    C, Bt, Ms, N = Readout.COMPLETION, Readout.BUTTON, Readout.MOUSE, Readout.NONE
    assert layout.readouts.tolist() == [C, Bt, Ms, C, Bt, Ms, C, Bt, Ms, N]
    # each readout sits at the token right before the token it predicts
    for kind, seg in ((Readout.COMPLETION, Segment.PHASE), (Readout.BUTTON, Segment.BUTTON),
                      (Readout.MOUSE, Segment.MOUSE)):
        pos = layout.positions(kind)
        assert pos.numel() == 3
        assert layout.segments[pos + 1].tolist() == [seg] * 3
        assert layout.steps[pos + 1].tolist() == [0, 1, 2]


def test_token_ids_are_placed_by_segment():
    layout = SuffixLayout.build(2)
    ids = layout.token_ids(torch.tensor([[5, 6]]), torch.tensor([[100, 200]]), torch.tensor([[7, 8]]))
    assert ids.tolist() == [[0, 5, 100, 7, 6, 200, 8]]


def test_prefix_is_bidirectional_suffix_causal_and_padding_invisible():
    img, txt, pad = Segment.IMAGE, Segment.TEXT, Segment.PAD
    segs = torch.tensor([[img, img, txt, pad, Segment.START, Segment.PHASE, Segment.BUTTON]])
    allowed = prefix_lm_allowed(segs)[0]
    assert allowed[0, 2] and allowed[2, 0]          # image <-> text both ways
    assert not allowed[:, 3][torch.arange(7) != 3].any()  # nobody attends the pad
    assert not allowed[:3, 4:].any()                 # prefix never sees the suffix
    assert allowed[4:, :3].all()                     # suffix sees the whole prefix
    assert allowed[5, 4] and not allowed[4, 5] and not allowed[5, 6]  # causal suffix
