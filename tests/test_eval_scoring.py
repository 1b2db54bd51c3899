"""E1 score streams and greedy inference: one definition of the per-step readout for E1 and E2.

Tiny random exports (``eval_fixtures.make_export``) scored on hand-built episodes (random frames and
actions, no bank), so each check is about the schedule and the conditioning alone:
- greedy ``predict`` feeds exactly the argmax of the posterior it returns (How-ON);
- teacher-forcing a ``predict`` chunk's own actions through ``score_episodes`` gives ``predict``'s
  posteriors/scores (How-ON, How-OFF, a baseline);
- sampled How-ON scoring is batch- and order-invariant;
- what each readout may depend on (stride 1: frames + instruction only; stride 4: earlier actions
  of the chunk; the BPT sampling seed: How-ON only).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.completion.targets import NO_EVENT
from prismatic_cab.eval.closed_loop.envs import instruction_of
from prismatic_cab.eval.detection.bank import BankEpisode, EpisodeData
from prismatic_cab.eval.detection.scoring import score_episodes
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.models.batch import PolicyBatch

TASKS = ("mine:oak_log", "craft:crafting_table", "combat:cow")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    root = tmp_path_factory.mktemp("exports")
    policies = {name: EvalPolicy.load(make_export(root / name, tiny_config(name), seed=i))
                for i, name in enumerate(("how-on", "how-off", "binary"))}
    # two frames three steps apart (``model.frame_spacing``): E1 and E2 must stack the same lines
    policies["spaced"] = EvalPolicy.load(make_export(root / "spaced", tiny_config("how-on", num_frames=2,
                                                                                   frame_spacing=3), seed=3))
    return policies


def _episode(policy: EvalPolicy, name: str, task: str, length: int, seed: int) -> EpisodeData:
    rng = np.random.default_rng(seed)
    size = policy.preprocessing.frame_size
    tok = policy.policy.action_tokenizer
    return EpisodeData(BankEpisode(name, task, instruction_of(task), None, "test", None, length),
                       rng.integers(0, 256, (length, size, size, 3), dtype=np.uint8),
                       rng.integers(0, tok.num_buttons, length).astype(np.int64),
                       rng.integers(0, tok.num_mouse, length).astype(np.int64))


def _frames_at(policy: EvalPolicy, frames: np.ndarray, t: int) -> np.ndarray:
    """E2's frame window at step t: the history up to t through ``stack_frames``."""
    return policy.stack_frames(list(frames[: t + 1]))


# --------------------------------------------------------------------------------------------- 1
def test_greedy_predict_feeds_the_argmax_of_its_posterior(exports):
    policy = exports["how-on"]
    rng = np.random.default_rng(0)
    size = policy.preprocessing.frame_size
    frames = torch.as_tensor(rng.integers(0, 256, (3, policy.num_frames, size, size, 3), dtype=np.uint8))
    ids, mask = policy.encode_instructions([instruction_of(t) for t in TASKS])
    pred = policy.policy.predict(frames, ids, mask, chunk_len=4, greedy=True)
    argmax = pred.completion.argmax(-1)
    assert torch.equal(pred.bpt_ids, argmax)
    assert len(torch.unique(argmax)) > 1, "the posteriors must not share one argmax (a constant feed would pass)"
    # the actions were decoded conditioned on exactly those tokens: a teacher-forced pass over them agrees
    n, c = argmax.shape
    forced = PolicyBatch(frames=frames, text_ids=ids, text_mask=mask, bpt_ids=argmax, button_ids=pred.button_ids,
                         mouse_ids=pred.mouse_ids, event_offset=torch.full((n, c), NO_EVENT, dtype=torch.long),
                         step_mask=torch.ones(n, c, dtype=torch.bool), action_mask=torch.ones(n, c, dtype=torch.bool))
    with torch.no_grad():
        full = policy.policy(forced)
    torch.testing.assert_close(pred.button_logits, full.button_logits, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(pred.mouse_logits, full.mouse_logits, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(pred.completion, full.completion.softmax(-1), atol=2e-6, rtol=1e-5)


# --------------------------------------------------------------------------------------------- 2
@pytest.mark.parametrize("name", ["how-on", "how-off", "binary", "spaced"])
def test_e1_teacher_forcing_of_a_predict_chunk_reproduces_its_readouts(exports, name):
    policy = exports[name]
    stride, length = 4, 10  # queries at 0, 4, 8 (the last chunk is cut at the episode end)
    data = _episode(policy, f"ep-{name}", "mine:oak_log", length, seed=1)
    starts = list(range(0, length, stride))
    frames = torch.as_tensor(np.stack([_frames_at(policy, data.frames, s) for s in starts]))
    ids, mask = policy.encode_instructions([data.episode.instruction] * len(starts))
    pred = policy.policy.predict(frames, ids, mask, chunk_len=stride, greedy=True)
    # the bank's recorded actions are the chunk's own executed ones
    data.button_ids = pred.button_ids.numpy().reshape(-1)[:length].astype(np.int64)
    data.mouse_ids = pred.mouse_ids.numpy().reshape(-1)[:length].astype(np.int64)
    [out] = score_episodes(policy, [data], stride=stride, greedy=True, seed=5)
    if policy.is_bpt:
        expected = pred.completion.double().numpy().reshape(-1, pred.completion.shape[-1])[:length]
        np.testing.assert_allclose(out.posteriors, expected, atol=1e-5, rtol=0)
        vocab = policy.policy.completion_head.vocab
        np.testing.assert_allclose(out.scores(policy), vocab.score(expected, "full"), atol=1e-5, rtol=0)
    else:
        expected = pred.completion_score.double().numpy().reshape(-1)[:length]
        np.testing.assert_allclose(out.scores(policy), expected, atol=1e-5, rtol=1e-5)


def test_a_spaced_stack_shows_the_frames_spacing_steps_apart_padded_with_step_zero(exports):
    policy = exports["spaced"]
    frames = np.arange(10)[:, None, None, None] * np.ones((1, 2, 2, 3), dtype=np.uint8)
    assert [int(f[0, 0, 0]) for f in policy.stack_frames(list(frames[:9]))] == [5, 8]
    assert [int(f[0, 0, 0]) for f in policy.stack_frames(list(frames[:2]))] == [0, 1]
    assert [int(f[0, 0, 0]) for f in policy.stack_frames(list(frames[5:9]))] == [5, 8]  # a rollout's kept frames
    assert policy.history_span == 4


# --------------------------------------------------------------------------------------------- 3
def test_sampled_how_on_scoring_is_batch_and_order_invariant(exports):
    policy = exports["how-on"]
    data = [_episode(policy, f"ep-{i}", task, length, seed=10 + i)
            for i, (task, length) in enumerate(zip(TASKS, (9, 12, 7)))]
    kw = {"stride": 4, "greedy": False, "seed": 3}
    big = score_episodes(policy, data, batch_size=16, **kw)
    one = score_episodes(policy, data, batch_size=1, **kw)
    rev = score_episodes(policy, data[::-1], batch_size=16, **kw)[::-1]
    for a, b, c in zip(big, one, rev):
        assert a.episode == b.episode == c.episode
        np.testing.assert_allclose(b.posteriors, a.posteriors, atol=1e-5, rtol=0)
        np.testing.assert_allclose(c.posteriors, a.posteriors, atol=1e-5, rtol=0)
    greedy = score_episodes(policy, data, batch_size=16, stride=4, greedy=True)
    assert any(np.abs(g.posteriors - a.posteriors).max() > 1e-3 for g, a in zip(greedy, big)), \
        "sampling must draw other tokens than the argmax somewhere, or this test proves nothing"


# --------------------------------------------------------------------------------------------- 4
def _max_diff(a, b) -> np.ndarray:
    """Per-step max |a - b| over the posterior classes."""
    return np.abs(a.posteriors - b.posteriors).max(-1)


def test_stride_one_readouts_depend_on_frames_and_instruction_only(exports):
    policy = exports["how-on"]
    a = _episode(policy, "ep-a", "mine:oak_log", 8, seed=20)
    b = _episode(policy, "ep-a", "mine:oak_log", 8, seed=21)
    b.frames = a.frames  # same frames and instruction, other recorded actions
    [oa], [ob] = (score_episodes(policy, [d], stride=1, greedy=False, seed=0) for d in (a, b))
    assert not np.array_equal(a.button_ids, b.button_ids)
    np.testing.assert_allclose(ob.posteriors, oa.posteriors, atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ["how-on", "how-off"])
def test_stride_four_readouts_see_the_chunks_earlier_actions_only(exports, name):
    policy = exports[name]
    a = _episode(policy, "ep-a", "mine:oak_log", 12, seed=30)
    b = _episode(policy, "ep-a", "mine:oak_log", 12, seed=30)
    b.button_ids[4] = (a.button_ids[4] + 1) % policy.policy.action_tokenizer.num_buttons
    b.mouse_ids[4] = (a.mouse_ids[4] + 1) % policy.policy.action_tokenizer.num_mouse
    [oa], [ob] = (score_episodes(policy, [d], stride=4, greedy=True) for d in (a, b))
    diff = _max_diff(oa, ob)
    assert diff[[0, 1, 2, 3, 4, 8, 9, 10, 11]].max() < 1e-6, diff  # before the change, and the next chunk
    assert diff[5:8].min() > 1e-4, diff                          # later steps of the same chunk


def test_sampling_seed_moves_how_on_readouts_only(exports):
    data = {n: _episode(exports[n], "ep-s", "craft:crafting_table", 12, seed=40) for n in ("how-on", "how-off")}
    out = {(n, s): score_episodes(exports[n], [data[n]], stride=4, greedy=False, seed=s)[0]
           for n in data for s in (0, 1)}
    assert _max_diff(out["how-off", 0], out["how-off", 1]).max() < 1e-6  # How-OFF never sees a BPT token
    on = _max_diff(out["how-on", 0], out["how-on", 1])
    assert on[0] < 1e-6  # the first readout of a chunk precedes every drawn token
    assert on.max() > 1e-3, on


@pytest.mark.parametrize("name", ["how-on", "how-off", "binary"])
def test_first_position_holds_each_chunks_position_zero_readout(exports, name):
    """Detection at position 0: every step of a chunk gets the chunk's first readout, which is exactly the
    deployed stream's readout at the chunk's first step (and differs from it later in the chunk)."""
    policy = exports[name]
    data = [_episode(policy, "ep-a", "mine:oak_log", 11, seed=40)]
    [deployed] = score_episodes(policy, data, stride=4, greedy=False, seed=1)
    [held] = score_episodes(policy, data, stride=4, greedy=False, seed=1, first_position=True)
    a, b = (o.scores(policy) if o.posteriors is None else o.posteriors for o in (deployed, held))
    starts = [0, 0, 0, 0, 4, 4, 4, 4, 8, 8, 8]
    np.testing.assert_allclose(b, a[starts], atol=1e-6, rtol=0)
    assert np.abs(a - a[starts]).max() > 1e-4, "the deployed stream must move within a chunk"
