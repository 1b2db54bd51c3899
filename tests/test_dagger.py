"""DAgger data (eval/closed_loop/dagger.py, rollout's labeller): the policy's states, the expert's labels."""

from __future__ import annotations

import json

import pytest
from conftest import tiny_config
from eval_fixtures import fill_disk_after, make_export

from prismatic_cab.data.vpt.writer import ActionLogger
from prismatic_cab.eval.closed_loop.dagger import SETTINGS_FILE, SUMMARY_FILE, record_dagger
from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts import make_expert

pytestmark = pytest.mark.usefixtures("one_torch_thread")
TASK, SEED, HORIZON = "mine:oak_log", 17, 24
STATE = ("xpos", "zpos", "yaw", "pitch", "isGuiOpen", "stats", "inventory")
ACTION = ("mouse", "keyboard", "hotbar")


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return EvalPolicy.load(make_export(tmp_path_factory.mktemp("exports") / "how_off", tiny_config("how-off"), 3))


def _record(policy, out, seed=SEED, sample_seed=1, **kwargs) -> list[dict]:
    """One episode recorded to ``out`` (the policy's draws seeded by ``sample_seed``); returns its jsonl lines."""
    def make_env(spec):
        env = TestbedEnv(spec.tasks, max_steps=HORIZON)
        env.record_to(out, "ep")
        return env
    run_episodes(policy, [EpisodeSpec("ep", (TASK,), seed)], make_env, seed=sample_seed, batch_size=1,
                 on_done=lambda result, env: env.close(), **kwargs)
    return [json.loads(line) for line in (out / "ep.jsonl").read_text().splitlines()]


def _spy_labeller(labels: list):
    def make(spec, env):
        expert = make_expert(env.env, seed=spec.seed, noise=0.0)

        def label():
            labels.append(expert())
            return labels[-1]
        return label
    return make


def test_lines_hold_the_labels_while_the_policy_acts(policy, tmp_path):
    plain = _record(policy, tmp_path / "plain")
    labels = []
    dagger = _record(policy, tmp_path / "dagger", make_labeller=_spy_labeller(labels))
    assert len(plain) == len(dagger) == len(labels) == HORIZON
    # the executed episode is the policy's own: asking the expert changes nothing of it
    assert [{k: x[k] for k in STATE} for x in dagger] == [{k: x[k] for k in STATE} for x in plain]
    # every line's action is the expert's answer for that state (the writer's own formatting of the label)
    logger = ActionLogger()
    assert [{k: x[k] for k in ("mouse", "keyboard")} for x in dagger] == \
        [{k: v for k, v in logger.fields(a, (x["mouse"]["x"], x["mouse"]["y"])).items() if k in ("mouse", "keyboard")}
         for a, x in zip(labels, dagger)]
    assert [x["mouse"] for x in dagger] != [x["mouse"] for x in plain]   # ... which is not what the policy did


def test_expert_share_one_executes_the_labels(policy, tmp_path):
    """beta = 1: the episode is the scripted expert's own (scripted control with the same expert)."""
    scripted = _record(policy, tmp_path / "scripted",
                       make_actor=lambda spec, env: make_expert(env.env, seed=spec.seed, noise=0.0))
    dagger = _record(policy, tmp_path / "dagger", make_labeller=_spy_labeller([]), expert_share=1.0)
    assert [{k: x[k] for k in STATE + ACTION} for x in dagger] == [{k: x[k] for k in STATE + ACTION} for x in scripted]


def test_expert_share_needs_a_labeller_and_learned_control(policy, tmp_path):
    with pytest.raises(ValueError, match="expert_share"):
        _record(policy, tmp_path / "a", expert_share=0.5)
    with pytest.raises(ValueError, match="learned control"):
        _record(policy, tmp_path / "b", make_labeller=_spy_labeller([]),
                make_actor=lambda spec, env: make_expert(env.env, seed=spec.seed))
    with pytest.raises(ValueError, match="only written to a recording"):
        env = TestbedEnv((TASK,), max_steps=4)
        env.reset(SEED)
        env.step({}, label={})


def test_record_dagger_folder_resumes_and_refuses_other_settings(policy, tmp_path):
    export, out = policy.export_dir, tmp_path / "dagger"
    summary = record_dagger(out, export, [TASK], 2, seed=100, expert_share=0.5, horizon=HORIZON)
    names = sorted(p.name for p in out.glob("*.jsonl"))
    assert names == ["mine-oak_log-d100-0000.jsonl", "mine-oak_log-d100-0001.jsonl"]
    assert [e["seed"] for e in summary["episodes"]] == [100 * 100_000, 100 * 100_000 + 1]   # train-split seeds
    assert 0.2 < summary["executed_expert_share"] < 0.8 and (out / SUMMARY_FILE).is_file()
    stamp = {p: p.stat().st_mtime_ns for p in out.glob("*.mp4")}
    assert record_dagger(out, export, [TASK], 2, seed=100, expert_share=0.5, horizon=HORIZON) == summary
    assert {p: p.stat().st_mtime_ns for p in out.glob("*.mp4")} == stamp   # done episodes are not rolled out again
    with pytest.raises(ValueError, match=f"{SETTINGS_FILE}.*expert_share"):
        record_dagger(out, export, [TASK], 2, seed=100, expert_share=0.25, horizon=HORIZON)
    with pytest.raises(ValueError, match=f"{SETTINGS_FILE}.*greedy_actions"):
        record_dagger(out, export, [TASK], 2, seed=100, expert_share=0.5, horizon=HORIZON, greedy_actions=True)
    with pytest.raises(ValueError, match=f"{SETTINGS_FILE}.*view"):
        record_dagger(out, export, [TASK], 2, seed=100, expert_share=0.5, horizon=HORIZON, view="observable")


@pytest.mark.parametrize("view", ["privileged", "observable"])
def test_the_labelling_expert_has_the_view_asked_for(policy, tmp_path, view):
    """beta = 1 through ``record_dagger``: the folder's episode is that view's scripted expert's own."""
    record_dagger(tmp_path / "dagger", policy.export_dir, [TASK], 1, seed=100, expert_share=1.0, horizon=HORIZON,
                  view=view)
    lines = (tmp_path / "dagger" / "mine-oak_log-d100-0000.jsonl").read_text().splitlines()
    dagger = [json.loads(line) for line in lines]
    scripted = {v: _record(policy, tmp_path / v, seed=100 * 100_000,
                           make_actor=lambda spec, env, v=v: make_expert(env.env, seed=spec.seed, view=v))
                for v in ("privileged", "observable")}
    assert scripted["privileged"] != scripted["observable"]   # the seed's log starts out of view: the views differ
    assert [{k: x[k] for k in STATE + ACTION} for x in dagger] == \
        [{k: x[k] for k in STATE + ACTION} for x in scripted[view]]


def test_a_stop_mid_rollout_drops_the_unpublished_recordings_and_the_rerun_resumes(policy, tmp_path, monkeypatch):
    """The policy path of every recorded rollout (banks and DAgger share it: ``closed_loop.recorded``)."""
    out = tmp_path / "dagger"
    fill_disk_after(monkeypatch, 5)
    with pytest.raises(OSError):
        record_dagger(out, policy.export_dir, [TASK], 2, seed=101, horizon=HORIZON)
    assert not [p for p in out.rglob("*") if ".tmp" in p.name] and not list(out.rglob("*.mp4"))
    monkeypatch.undo()
    summary = record_dagger(out, policy.export_dir, [TASK], 2, seed=101, horizon=HORIZON)
    assert len(summary["episodes"]) == 2 and len(list(out.glob("*.mp4"))) == 2


def test_executed_labels_record_the_policys_own_episode(policy, tmp_path):
    """labels "executed": no expert is asked, every line is what the policy did (a bank's kind of episode)."""
    record_dagger(tmp_path / "own", policy.export_dir, [TASK], 1, seed=100, horizon=HORIZON, labels="executed")
    own = [json.loads(x) for x in (tmp_path / "own" / "mine-oak_log-d100-0000.jsonl").read_text().splitlines()]
    plain = _record(policy, tmp_path / "plain", seed=100 * 100_000, sample_seed=100)   # record_dagger's draws
    labelled = [json.loads(x) for x in
                (record_dagger(tmp_path / "dagger", policy.export_dir, [TASK], 1, seed=100, horizon=HORIZON) and
                 (tmp_path / "dagger" / "mine-oak_log-d100-0000.jsonl").read_text().splitlines())]
    assert [{k: x[k] for k in STATE + ACTION} for x in own] == [{k: x[k] for k in STATE + ACTION} for x in plain]
    assert [{k: x[k] for k in STATE} for x in labelled] == [{k: x[k] for k in STATE} for x in own]   # same episode
    assert [x["mouse"] for x in labelled] != [x["mouse"] for x in own]     # ... whose expert labels differ
    with pytest.raises(ValueError, match="expert_share: expected 0 with labels 'executed'"):
        record_dagger(tmp_path / "x", policy.export_dir, [TASK], 1, seed=100, horizon=HORIZON, labels="executed",
                      expert_share=0.5)
    with pytest.raises(ValueError, match="labels: expected one of"):
        record_dagger(tmp_path / "y", policy.export_dir, [TASK], 1, seed=100, horizon=HORIZON, labels="steady")
