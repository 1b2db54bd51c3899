"""E2 under scripted control: the testbed expert acts, the policy only scores, the wrapper switches (issue 11).

Why these checks: scripted control is only meaningful if (1) the executed actions are the expert's, step for
step, (2) under FS the policy is never asked (nothing reads its scores), (3) under CD the switch is the
policy's wrapper's, and (4) a results folder never mixes the two controls. ``stop_on_success`` must end an
episode only once its outcome can no longer change, and banks keep the full horizon.
"""

from __future__ import annotations

import pytest
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.eval.app.config import EvaluateConfig
from prismatic_cab.eval.closed_loop.e2 import run_e2
from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, run_episodes
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.experts import make_expert

COMPOSITE = ("mine:oak_log", "craft:crafting_table")
SEED, HORIZON = 5, 1800

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    return make_export(tmp_path_factory.mktemp("exports") / "cab", tiny_config("how-on"), seed=0)


def _expert(spec, env):
    return make_expert(env.env, seed=spec.seed, noise=0.0)


def _by_hand(switch_at: int, horizon: int) -> list:
    """The same expert episode stepped directly, switching at ``switch_at``: the reference outcome."""
    env = TestbedEnv(COMPOSITE, max_steps=horizon)
    env.reset(SEED)
    expert = make_expert(env.env, seed=SEED, noise=0.0)
    for t in range(horizon):
        if t == switch_at:
            env.set_active(1)
        env.step(expert())
        if env.active == 1 and all(s is not None for s in env.first_success):
            break
    return env.first_success


def test_scripted_fs_executes_the_experts_actions_and_never_queries_the_policy(export, monkeypatch):
    policy = EvalPolicy.load(export)
    monkeypatch.setattr(policy.policy, "predict", lambda *a, **k: pytest.fail("FS under scripted control "
                                                                             "must not query the policy"))
    spec = EpisodeSpec("comp", COMPOSITE, SEED)
    (result,), _ = run_episodes(policy, [spec], lambda s: TestbedEnv(s.tasks, max_steps=HORIZON), switching="fs",
                                make_actor=_expert, stop_on_success=True)
    assert result.switch_steps == [HORIZON // 2]
    assert result.first_success == _by_hand(HORIZON // 2, HORIZON)   # the expert's actions, step for step
    assert result.success and HORIZON // 2 < result.length < HORIZON   # stopped once both succeeded
    # without stop_on_success (how banks are rolled out) the episode keeps the full horizon
    (full,), _ = run_episodes(policy, [spec], lambda s: TestbedEnv(s.tasks, max_steps=HORIZON), switching="fs",
                              make_actor=_expert, stop_on_success=False)
    assert full.length == HORIZON and full.first_success == result.first_success


def test_scripted_cd_switches_by_the_policys_scores(export, monkeypatch):
    policy = EvalPolicy.load(export)
    calls = []
    predict = policy.policy.predict

    def spy(*a, **k):
        calls.append(1)
        return predict(*a, **k)

    monkeypatch.setattr(policy.policy, "predict", spy)
    spec = EpisodeSpec("comp", COMPOSITE, SEED)
    make_env = lambda s: TestbedEnv(s.tasks, max_steps=400)  # noqa: E731
    (fires,), _ = run_episodes(policy, [spec], make_env, switching="cd", rule=SwitchRule("full", -1.0, 1),
                               make_actor=_expert, stop_on_success=True, greedy=True)
    assert fires.switch_steps == [0]   # theta below every score: the wrapper switches at once ...
    assert len(calls) == 1              # ... and with no switch left to decide the policy is not asked again
    assert fires.first_success == _by_hand(0, 400)   # ... and the expert then follows the second instruction
    (never,), _ = run_episodes(policy, [spec], make_env, switching="cd", rule=SwitchRule("full", 1e9, 1),
                               make_actor=_expert, stop_on_success=True, greedy=True)
    assert never.switch_steps == [] and never.first_success[0] is not None and never.first_success[1] is None
    assert len(calls) == 1 + 400 // 4   # a switch stays possible: one query per stride-4 chunk
    assert never.length == 400   # the first subtask succeeded but no switch came: the outcome stays open


def test_a_results_folder_holds_one_control(export, tmp_path):
    kw = {"calibration": None, "switching": ["fs"], "tasks": ["mine:dirt"], "episodes_per_task": 1,
          "horizon": 8, "videos_per_task": 0}
    records, _ = run_e2([str(export)], tmp_path / "e2", control="scripted", **kw)
    assert [r["control"] for r in records] == ["scripted"]
    with pytest.raises(ValueError, match="holds episodes under scripted control, this run is learned"):
        run_e2([str(export)], tmp_path / "e2", control="learned", **kw)
    with pytest.raises(ValueError, match="control"):
        run_e2([str(export)], tmp_path / "other", control="scripted", env="minestudio", **kw)


def test_config_refuses_scripted_control_off_the_testbed():
    with pytest.raises(ValueError, match="control"):
        EvaluateConfig(mode="e2", out="x", exports=["e"], control="scripted", env="minestudio")
    with pytest.raises(ValueError, match="control"):
        EvaluateConfig(mode="e2", out="x", exports=["e"], control="puppet")
    with pytest.raises(ValueError, match="expert_noise"):
        EvaluateConfig(mode="e2", out="x", exports=["e"], control="scripted", expert_noise=1.5)


def test_e2_times_switches_against_the_offline_t_star_of_a_switching_off_reference(export, tmp_path, monkeypatch):
    """The paper's t* is *offline*: a switch before sub-task 1 is done must count as Premature even when the
    closed-loop episode then never completes sub-task 1 (a closed-loop t* would drop exactly that episode)."""
    from prismatic_cab.eval.closed_loop import e2 as e2_module
    from prismatic_cab.eval.closed_loop.e2_metrics import summarize_e2
    from prismatic_cab.sim.seeds import episode_seed

    tasks, horizon = ("combat:cow", "smelt:cooked_beef"), 200
    env = TestbedEnv(tasks, max_steps=horizon)
    env.reset(episode_seed("e2", 0, 0))
    expert = make_expert(env.env, seed=episode_seed("e2", 0, 0), noise=0.0)
    for _ in range(horizon):   # the offline reference by hand: switching OFF until sub-task 1 succeeds
        env.step(expert())
        if env.first_success[0] is not None:
            break
    t_star = env.first_success[0]
    assert t_star is not None and horizon // 2 < t_star - 20   # FS switches at 100: premature by the offline t*
    kw = {"calibration": None, "switching": ["fs"], "tasks": ["+".join(tasks)], "episodes_per_task": 1,
          "horizon": horizon, "videos_per_task": 0, "control": "scripted"}
    (record,), speed = run_e2([str(export)], tmp_path / "e2", **kw)
    assert record["switch_step"] == horizon // 2 and record["t_star"] == t_star
    (reference,) = e2_module.read_finished(tmp_path / "e2" / e2_module.REFERENCE_FILE)
    assert reference["switching"] == "off" and reference["length"] == t_star + 1   # stopped at its first success
    entry = summarize_e2([record], bootstrap=20)["entries"][0]
    assert (entry["premature"], entry["hit"], entry["overrun"], entry["n_timed"]) == (1.0, 0.0, 0.0, 1)
    assert record["first_success"][0] is None and entry["n_first_done"] == 0   # closed loop never finished it
    # resumed: neither the episode nor its reference runs again
    monkeypatch.setattr(e2_module, "run_episodes", lambda _p, todo, *a, **k: (todo and pytest.fail("rerun"), {}))
    (again,), _ = run_e2([str(export)], tmp_path / "e2", **kw)
    assert again["t_star"] == t_star


def test_a_results_folder_refuses_other_weights_under_the_same_name_naming_the_file(export, tmp_path):
    """Episodes and switching-OFF references of an export name pin its weights: a retrained export under
    that name is refused (not mixed in), naming the file that holds the older episodes."""
    from prismatic_cab.eval.closed_loop import e2 as e2_module

    kw = {"calibration": None, "switching": ["fs"], "tasks": ["+".join(COMPOSITE)], "episodes_per_task": 1,
          "horizon": 8, "videos_per_task": 0, "control": "scripted"}
    out = tmp_path / "e2"
    run_e2([str(export)], out, **kw)
    retrained = make_export(tmp_path / "retrained" / "cab", tiny_config("how-on"), seed=1)
    with pytest.raises(ValueError, match=f"{e2_module.EPISODES_FILE}: episodes of 'cab' were run with other"):
        run_e2([str(retrained)], out, **kw)
    (out / e2_module.EPISODES_FILE).unlink()   # only the references are left from the old weights
    with pytest.raises(ValueError, match=f"{e2_module.REFERENCE_FILE}: episodes of 'cab' were run with other"):
        run_e2([str(retrained)], out, **kw)
    assert len(run_e2([str(export)], out, **kw)[0]) == 1   # the original weights resume in the same folder
