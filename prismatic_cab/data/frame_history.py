"""Which recorded steps a model's F stacked frames show at step t: one rule for training and evaluation.

The training crops (``CropDataset``), E1's per-step scoring (``eval.detection.scoring``) and E2's rollouts
(``eval.exported.policy.EvalPolicy.stack_frames``) all build the frame stack from this module, so the history
a model was trained on is the history it is judged on. ``model.frame_spacing`` S (1 = contiguous frames, the
paper's setting; its implementation "supports configurable frame sampling") puts the F frames S steps apart:
t - (F-1)S, ..., t - S, t. Why a spacing: the E1 window is |t - t*| <= 20 steps, and a contiguous pair of frames
shows what changed in the last step only, so "the log vanished 10 steps ago" and "the log vanished 300 steps ago"
look alike; a pair 20 steps apart tells them apart. Steps before the first available line repeat the first line
(the recording's step 0 in evaluation; the stored segment's first line in training, which holds enough context
lines that this only happens where the recording itself starts: ``CropDataset`` checks it).
"""

from __future__ import annotations


def history_span(num_frames: int, frame_spacing: int) -> int:
    """How many consecutive lines, t included, the stack reaches back over: (F - 1) * S + 1."""
    if num_frames < 1 or frame_spacing < 1:
        raise ValueError(f"num_frames and frame_spacing: expected integers >= 1, got {num_frames}, {frame_spacing}")
    return (num_frames - 1) * frame_spacing + 1


def history_lines(t: int, num_frames: int, frame_spacing: int, first: int = 0) -> list[int]:
    """The F line indices the stack at step ``t`` shows, oldest first, none before ``first``."""
    history_span(num_frames, frame_spacing)
    return [max(first, t - k * frame_spacing) for k in range(num_frames - 1, -1, -1)]
