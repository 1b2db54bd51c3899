"""BPTVocab: the paper's binning (checked against a direct transcription), centres, kernels, scores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from prismatic_cab.completion import BPTVocab


def reference_name(d: int, K: int) -> str:
    """Appendix 'BPT label construction', written out case by case."""
    if abs(d) <= 1:
        return "Hit"
    if 2 <= abs(d) <= K - 1:
        b = abs(d) // 2
        return f"Before[{b}]" if d < 0 else f"After[{b}]"
    return "OW"


@pytest.mark.parametrize("K", [2, 3, 4, 5, 20, 21, 40, 60])
def test_binning_matches_the_paper(K):
    vocab = BPTVocab(K)
    assert vocab.size == 2 * ((K - 1) // 2) + 2
    d = np.arange(-3 * K, 3 * K + 1)
    labels = vocab.labels(d)
    assert [vocab.name(y) for y in labels] == [reference_name(int(x), K) for x in d]
    assert set(labels.tolist()) == set(range(vocab.size))  # every class is reachable


def test_default_vocabulary_and_examples():
    vocab = BPTVocab(20)
    assert vocab.size == len(vocab) == 20
    assert vocab.name(vocab.label(0)) == vocab.name(vocab.label(-1)) == "Hit"
    assert vocab.name(vocab.label(3)) == "After[1]" and vocab.name(vocab.label(-2)) == "Before[1]"
    assert vocab.name(vocab.label(19)) == "After[9]" and vocab.name(vocab.label(-19)) == "Before[9]"
    assert vocab.name(vocab.label(20)) == vocab.name(vocab.label(-20)) == "OW"
    # class ids are ordered along the timeline
    assert [vocab.center(y) for y in range(19)] == sorted(vocab.center(y) for y in range(19))


def test_centres():
    vocab = BPTVocab(20)
    for y in range(vocab.size):
        name = vocab.name(y)
        if name == "OW":
            assert abs(vocab.center(y)) == 20
        elif name == "Hit":
            assert vocab.center(y) == 0
        else:
            b = int(name.split("[")[1][:-1])
            assert vocab.center(y) == (2 * b if name.startswith("After") else -2 * b)


def test_kernels():
    vocab = BPTVocab(20)
    delta = vocab.centers()
    ow = np.arange(vocab.size) == vocab.ow_id
    full = vocab.weights("full")
    np.testing.assert_allclose(full, np.maximum(0, 20 - np.abs(delta)))
    assert full[vocab.ow_id] == 0 and full[vocab.hit_id] == 20
    np.testing.assert_allclose(vocab.weights("before"), np.where((delta <= 0) & ~ow, full, 0))
    np.testing.assert_allclose(vocab.weights("after"), np.where((delta >= 0) & ~ow, full, 0))
    np.testing.assert_allclose(vocab.weights("constant"), (~ow).astype(float))
    with pytest.raises(ValueError, match="unknown readout kernel"):
        vocab.weights("learned")


def test_score_is_distribution_level_proximity():
    """The paper's proposition: mass at far-before and far-after scores 0, unlike proximity of the mean."""
    vocab = BPTVocab(20)
    bimodal = np.zeros(vocab.size)
    bimodal[0] = bimodal[2 * vocab.num_side_bins] = 0.5  # Before[9] and After[9]
    assert vocab.score(bimodal) == pytest.approx(2.0)
    mean = float(bimodal @ vocab.centers())
    assert max(0, 20 - abs(mean)) == 20  # proximity of the mean would fire
    hit = np.eye(vocab.size)[vocab.hit_id]
    assert vocab.score(hit) == 20 and vocab.score(np.eye(vocab.size)[vocab.ow_id]) == 0


def test_score_vectorised_numpy_and_torch_agree():
    vocab = BPTVocab(20)
    p = np.random.default_rng(0).dirichlet(np.ones(vocab.size), size=(3, 5))
    for kind in ("full", "before", "after", "constant"):
        np.testing.assert_allclose(vocab.score(torch.tensor(p), kind).numpy(), vocab.score(p, kind))
        np.testing.assert_allclose(vocab.score(p, kind), (p * vocab.weights(kind)).sum(-1))
    np.testing.assert_allclose(vocab.score(p, "constant"), 1 - p[..., vocab.ow_id])
    with pytest.raises(ValueError, match="vocabulary size"):
        vocab.score(np.ones(7))


def test_bad_arguments():
    with pytest.raises(ValueError):
        BPTVocab(1)
    with pytest.raises(ValueError):
        BPTVocab(20).name(20)
