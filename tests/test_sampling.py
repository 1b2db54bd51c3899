"""``completion.sampling.inverse_cdf``: the one BPT-token sampler of evaluation and scheduled sampling, and its
tie rule (a uniform on a CDF boundary, rounding at the top of the CDF) pinned on exact binary fractions."""

from __future__ import annotations

import torch

from prismatic_cab.completion.sampling import inverse_cdf

#: exact in binary: the CDF is 0.25, 0.25, 0.75, 1.0 (token 1 has zero probability)
PROBS = torch.tensor([0.25, 0.0, 0.5, 0.25], dtype=torch.float64)


def draw(u: float, probs: torch.Tensor = PROBS) -> int:
    return int(inverse_cdf(probs[None], torch.tensor([u], dtype=torch.float64))[0])


def test_a_uniform_on_a_boundary_draws_the_bin_it_closes():
    assert draw(0.25) == 0        # c_0 = 0.25: bin 0 owns (0, 0.25]
    assert draw(0.75) == 2        # c_2 = 0.75: bin 2 owns (0.25, 0.75]
    assert draw(0.25 + 2 ** -40) == 2   # just past the boundary: the zero-probability token 1 is skipped


def test_u_zero_draws_token_zero_and_inside_a_bin_draws_that_bin():
    assert draw(0.0) == 0
    assert [draw(u) for u in (0.1, 0.5, 0.9)] == [0, 2, 3]


def test_the_top_of_the_cdf_never_runs_past_the_vocabulary():
    below_one = 1.0 - 2 ** -53
    assert draw(below_one) == 3
    assert draw(1.0) == 3                              # u = 1 (outside [0, 1)) still names the last token
    assert draw(1.5) == 3                              # so does anything past it (the clamp)
    trailing_zero = torch.tensor([0.5, 0.5, 0.0], dtype=torch.float64)
    assert draw(below_one, trailing_zero) == 1         # the last positive bin, not the zero-probability tail


def test_an_unnormalised_posterior_is_scaled_by_its_total():
    assert draw(0.5, PROBS * 3.0) == draw(0.5) == 2
    rounded = torch.tensor([0.25, 0.5, 0.25 - 2 ** -20], dtype=torch.float32)   # total below 1 (float rounding)
    assert draw(0.99999, rounded) == 2


def test_float32_posteriors_are_compared_in_float64():
    probs = torch.tensor([1 / 3, 1 / 3, 1 / 3], dtype=torch.float32)
    c0 = float(probs.double()[0])                      # the float32 1/3, exactly, in float64
    total = float(probs.double().sum())
    assert draw(c0 / total, probs) == 0 and draw(c0 / total + 2 ** -50, probs) == 1


def test_batch_shapes_are_kept_and_ids_are_long():
    probs = PROBS.expand(2, 3, 4)
    u = torch.tensor([[0.1, 0.5, 0.9], [0.25, 0.75, 0.0]], dtype=torch.float64)
    ids = inverse_cdf(probs, u)
    assert ids.dtype == torch.long and ids.tolist() == [[0, 2, 3], [0, 2, 0]]


def test_evaluation_and_scheduled_sampling_use_this_sampler():
    import inspect

    from prismatic_cab.eval.detection import scoring
    from prismatic_cab.models import policy

    assert "inverse_cdf(" in inspect.getsource(scoring.draw_from_posterior)
    assert "inverse_cdf(" in inspect.getsource(policy.CaBPolicy.scheduled_bpt_inputs)
    assert "cumsum" not in inspect.getsource(scoring) + inspect.getsource(policy)
