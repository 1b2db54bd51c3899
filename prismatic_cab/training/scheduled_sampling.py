"""Scheduled sampling's random numbers: a pure function of (run seed, step, position in the global batch).

Why: under How-ON, chunk positions >= 1 see the previous step's teacher-forced BPT token, so the
BPT loss can fall by copying the phase forward (issue 11). Scheduled sampling (``model.completion.
scheduled_sampling`` = p, default 0 = off, as the paper) feeds PHASE_t, with probability p per
step, a token sampled from the model's own posterior at that step instead of the label. The
uniforms deciding that are drawn for the whole global batch from (seed, step) and sliced by this
micro-batch's rows, so a step draws the same tokens for any world size, per-device batch and
accumulation, and a resumed run draws exactly what the uninterrupted one would.
"""

from __future__ import annotations

import numpy as np
import torch

_STREAM = 0x5A3D  # keeps this stream apart from any other (seed, step)-keyed draw


def scheduled_uniforms(seed: int, step: int, global_batch_size: int, chunk_len: int, start: int,
                       count: int) -> torch.Tensor:
    """(count, chunk_len, 2) float64 uniforms in [0, 1) for global-batch rows [start, start + count) of ``step``:
    [..., 0] decides whether the step is fed a sample, [..., 1] draws that sample (inverse CDF)."""
    if not 0 <= start and start + count <= global_batch_size:
        raise ValueError(f"rows [{start}, {start + count}) are outside a global batch of {global_batch_size}")
    rng = np.random.default_rng([seed, step, _STREAM])
    return torch.from_numpy(rng.random((global_batch_size, chunk_len, 2))[start:start + count])
