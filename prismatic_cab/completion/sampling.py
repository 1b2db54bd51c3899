"""The one inverse-CDF sampler of BPT tokens, shared by evaluation (How-ON decoding) and training (scheduled sampling).

Why one: E1/E2 and scheduled sampling both turn a posterior p_t and a uniform u in [0, 1) into a token; two
copies drifted apart once (float32 vs float64, ``<=`` vs ``<``), so a token drawn in training and one drawn in
evaluation from the same (p, u) could differ. Here, in the numpy/torch-only completion layer, models and
evaluation alike may import it.

The rule (pinned by ``tests/test_sampling.py``): in float64, with c_k = p_0 + ... + p_k and the total
c_{|Y|-1} (not assumed to be 1), the token is the number of c_k strictly below u * total. So

- a tie u * total == c_k gives token k (bin k owns (c_{k-1}, c_k]); u = 0 gives token 0;
- a token of zero probability is drawn only at such a tie (u * total == c_{k-1} == c_k) or at u = 0;
- rounding at the top cannot run past the vocabulary: u * total <= total, and any excess is clamped to the
  last token.
"""

from __future__ import annotations

import torch


def inverse_cdf(probs: torch.Tensor, uniforms: torch.Tensor) -> torch.Tensor:
    """(..., |Y|) posteriors and (...) uniforms in [0, 1) -> (...) token ids (long) by the rule above."""
    cdf = probs.double().cumsum(-1)
    ids = (cdf < uniforms.double()[..., None] * cdf[..., -1:]).sum(-1)
    return ids.clamp_max(probs.shape[-1] - 1)
