"""``learnable_readout``: the fitted readout separates a separable bank, is frozen, and depends only on its input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.core.learnable_readout import LearnableReadout, fit, window_labels


def posterior_bank(seed, n=24, T=90, V=20):
    rng = np.random.default_rng(seed)
    posts, t_stars = [], []
    for i in range(n):
        t_star = int(rng.integers(0, T)) if i % 3 else None
        p = rng.dirichlet(np.ones(V), size=T)
        p[:, V - 1] += 2.0  # out of window most of the time
        if t_star is not None:
            p[max(0, t_star - 20):t_star + 21, V // 2 - 1] += 4.0  # Hit mass inside the window
        posts.append(p / p.sum(1, keepdims=True))
        t_stars.append(t_star)
    return posts, t_stars


def test_learnable_readout_separates_a_separable_case_and_is_frozen():
    posts, t_stars = posterior_bank(0)
    r = fit(posts, t_stars, steps=80, seed=0)
    test_posts, test_t = posterior_bank(1)  # fresh episodes never given to fit
    for P, t in zip(test_posts, test_t):
        s = r(P)
        assert s.shape == (len(P),) and ((0 <= s) & (s <= 1)).all()
        np.testing.assert_array_equal(s > 0.5, window_labels(len(P), t) > 0)
    assert r(test_posts[0][0]).shape == ()
    again = LearnableReadout.from_json(json.loads(json.dumps(r.to_json())))
    np.testing.assert_array_equal(again(test_posts[1]), r(test_posts[1]))
    assert r.trained_on["n_episodes"] == 24 and len(r.trained_on["fingerprint"]) == 64


def test_learnable_readout_depends_only_on_what_it_is_given():
    posts, t_stars = posterior_bank(2, n=9)
    a = fit(posts, t_stars, steps=20, seed=3)
    fit(*posterior_bank(5, n=9), steps=20, seed=3)  # fitting on other data in between changes nothing
    b = fit(posts, t_stars, steps=20, seed=3)
    np.testing.assert_array_equal(a.W1, b.W1)
    assert a.trained_on == b.trained_on
    c = fit(*posterior_bank(5, n=9), steps=20, seed=3)
    assert c.trained_on["fingerprint"] != a.trained_on["fingerprint"]
    with pytest.raises(ValueError, match="inside and outside"):
        fit([posts[0]], [None], steps=1)
    with pytest.raises(ValueError, match="input size"):
        a(np.ones((3, 7)))
    with pytest.raises(ValueError, match="shapes"):
        LearnableReadout.from_json({**a.to_json(), "hidden": 5})
