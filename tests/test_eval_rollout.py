"""E2 closed loop: when switching happens (off / fs / cd), what the next query sees, resume, and rule refusal."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.conf import BPTCompletionConfig, ModelConfig
from prismatic_cab.eval.closed_loop import e2 as e2_module
from prismatic_cab.eval.closed_loop import envs as eval_envs
from prismatic_cab.eval.closed_loop.e2 import EPISODES_FILE, run_e2
from prismatic_cab.eval.closed_loop.envs import instruction_of
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
from prismatic_cab.eval.core.calibration_file import CalibrationEntry, CalibrationFile
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.eval.exported.policy import EvalPolicy

COMPOSITE = ("mine:oak_log", "craft:crafting_table")
SINGLE = ("mine:dirt",)
C0, C1, S = instruction_of(COMPOSITE[0]), instruction_of(COMPOSITE[1]), instruction_of(SINGLE[0])


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    return make_export(tmp_path_factory.mktemp("exports") / "cab", tiny_config("how-on"), seed=0)


class SpyEnv(eval_envs.TestbedEnv):
    """The testbed env, counting steps and logging every change of the active sub-instruction."""

    def __init__(self, tasks, max_steps):
        super().__init__(tasks, max_steps=max_steps)
        self.t, self.set_calls, self.active_log = 0, [], []

    def step(self, action):
        self.active_log.append(self.active)  # the sub-instruction active while step t runs
        self.t += 1
        return super().step(action)

    def set_active(self, index):
        self.set_calls.append((self.t, index))
        super().set_active(index)


def _run(export, monkeypatch, specs, horizon, **kw):
    """Roll ``specs`` out in one group; returns results, envs and the queries as (step, instructions)."""
    policy = EvalPolicy.load(export)
    envs, queries = {}, []
    encode = policy.encode_instructions

    def spy(texts):
        queries.append((next(iter(envs.values())).t, list(texts)))
        return encode(texts)

    monkeypatch.setattr(policy, "encode_instructions", spy)

    def make_env(spec):
        envs[spec.key] = SpyEnv(spec.tasks, horizon)
        return envs[spec.key]

    results, _ = run_episodes(policy, specs, make_env, stride=4, greedy=True, **kw)
    return {r.spec.key: r for r in results}, envs, queries


def test_fs_switches_at_half_the_horizon_and_the_next_query_uses_the_second_instruction(export, monkeypatch):
    specs = [EpisodeSpec("comp", COMPOSITE, 5), EpisodeSpec("single", SINGLE, 6)]
    results, envs, queries = _run(export, monkeypatch, specs, 21, switching="fs")
    assert results["comp"].switch_steps == [10] and envs["comp"].set_calls == [(10, 1)]  # floor(21 / 2)
    assert envs["comp"].active_log == [0] * 10 + [1] * 11
    # the chunk from step 8 is cut at 10: the policy is asked again at once, with the new instruction, and the
    # composite's chunks start from there (the single task keeps its own schedule)
    assert queries == [(0, [C0, S]), (4, [C0, S]), (8, [C0, S]), (10, [C1]), (12, [S]), (14, [C1]), (16, [S]),
                       (18, [C1]), (20, [S])]
    # a single task never switches
    assert results["single"].switch_steps == [] and envs["single"].set_calls == []
    assert envs["single"].active_log == [0] * 21
    assert all(r.length == len(r.scores) == 21 for r in results.values())


def test_cd_switches_at_once_below_theta_and_never_above_it(export, monkeypatch):
    specs = [EpisodeSpec("comp", COMPOSITE, 5), EpisodeSpec("single", SINGLE, 6)]
    low = SwitchRule("full", -1.0, 1)
    results, envs, queries = _run(export, monkeypatch, specs, 8, switching="cd", rule=low)
    assert results["comp"].switch_steps == [0] and envs["comp"].set_calls == [(0, 1)]  # one-shot, capped
    assert envs["comp"].active_log == [1] * 8
    assert queries == [(0, [C0, S]), (0, [C1]), (4, [C1, S])]
    # a single task's first Complete(t) is its "done" signal; its active index never changes
    assert results["single"].switch_steps == [0] and envs["single"].set_calls == []
    assert envs["single"].active_log == [0] * 8

    results, envs, queries = _run(export, monkeypatch, specs[:1], 8, switching="cd",
                                  rule=SwitchRule("full", 1e9, 1))
    assert results["comp"].switch_steps == [] and envs["comp"].set_calls == []
    assert queries == [(0, [C0]), (4, [C0])]
    with pytest.raises(ValueError, match="needs a calibrated rule"):
        run_episodes(EvalPolicy.load(export), specs, lambda s: SpyEnv(s.tasks, 8), switching="cd")


# --------------------------------------------------------------------------------------------- 9
def test_e2_resume_redoes_exactly_the_missing_episodes_after_a_torn_write(export, tmp_path, monkeypatch):
    kw = {"calibration": None, "switching": ["fs"], "tasks": ["mine:dirt"], "episodes_per_task": 2,
          "greedy": True, "horizon": 16, "videos_per_task": 0}
    ran = []
    real = e2_module.run_episodes

    def spy(policy, specs, *a, **k):
        ran.append([s.key for s in specs])
        return real(policy, specs, *a, **k)

    monkeypatch.setattr(e2_module, "run_episodes", spy)
    out = tmp_path / "e2"
    full, _ = run_e2([str(export)], out, **kw)
    path = out / EPISODES_FILE
    first, second = path.read_bytes().splitlines(keepends=True)
    assert [r["key"] for r in full] == ["cab|fs|mine:dirt|0000", "cab|fs|mine:dirt|0001"]
    assert json.loads(first) == full[0] and json.loads(second) == full[1]
    # a kill mid-write: the first record and half of the second one
    path.write_bytes(first + second[: len(second) // 2])
    ran.clear()
    resumed, _ = run_e2([str(export)], out, **kw)
    assert ran == [["cab|fs|mine:dirt|0001"]]  # only the missing episode is rolled out again
    data = path.read_bytes()
    assert data.startswith(first) and data.endswith(b"\n")
    assert [json.loads(line) for line in data.splitlines()] == full == resumed
    ran.clear()
    again, _ = run_e2([str(export)], out, **kw)  # a finished run: nothing left to do
    assert ran == [[]] and again == full and path.read_bytes() == data


# -------------------------------------------------------------------------------------------- 10
def _calibration(path, method, head="bpt", K=20):
    cal = CalibrationFile()
    cal.add(CalibrationEntry(method=method, rule=SwitchRule("full", 1.0, 4), head=head, K=K, readout="full"))
    return cal.save(path)


def test_e2_refuses_a_rule_calibrated_for_another_method_or_k(tmp_path):
    export = make_export(tmp_path / "k40", ModelConfig(completion=BPTCompletionConfig(how_on=True, K=40)), seed=1)
    kw = {"switching": ["cd"], "tasks": ["mine:dirt"], "episodes_per_task": 1, "horizon": 8}
    cases = [
        (_calibration(tmp_path / "k20.json", "k40/full", K=20),
         r"field 'methods.k40/full.K' is 20 but this run has K = 40"),
        (_calibration(tmp_path / "binary.json", "k40/full", head="binary", K=None),
         r"field 'methods.k40/full.head' is 'binary' but this run has head = 'bpt'"),
        (_calibration(tmp_path / "other.json", "other/full"), r"has no rule for method 'k40/full'"),
    ]
    for cal, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            run_e2([str(export)], tmp_path / "out", calibration=str(cal), **kw)
        assert str(cal) in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "out" / EPISODES_FILE).exists() or not (tmp_path / "out" / EPISODES_FILE).read_text()


def test_a_rollout_stacks_the_frames_its_model_was_trained_on(tmp_path, monkeypatch):
    """Two frames three steps apart (``model.frame_spacing``): every query sees steps t - 3 and t of its own episode
    (step 0 repeated before the start), so the rollout must keep more than F frames of history."""
    from prismatic_cab.eval.closed_loop import rollout as rollout_module

    policy = EvalPolicy.load(make_export(tmp_path / "spaced", tiny_config("how-on", num_frames=2, frame_spacing=3)))
    seen, stacks = [], []
    prep, stack = rollout_module._Running._prep, policy.stack_frames
    monkeypatch.setattr(rollout_module._Running, "_prep",
                        lambda self, frame: seen.append(prep(self, frame)) or seen[-1])
    monkeypatch.setattr(policy, "stack_frames", lambda history: stacks.append(stack(history)) or stacks[-1])
    run_episodes(policy, [EpisodeSpec("single", SINGLE, 6)], lambda spec: SpyEnv(spec.tasks, 13), stride=4,
                 greedy=True, switching="off")
    assert len(stacks) == 4 and len(seen) >= 13  # queries at steps 0, 4, 8, 12
    for t, got in zip((0, 4, 8, 12), stacks):
        want = [seen[max(0, t - 3)], seen[t]]
        assert all(np.array_equal(g, w) for g, w in zip(got, want)), f"the stack at step {t}"
    assert not np.array_equal(seen[9], seen[12]), "the frames must differ, or equality proves nothing"
