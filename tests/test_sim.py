"""The embedded testbed: MineStudio-style interfaces, determinism, experts, GUI crafting, death, recorder."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from prismatic_cab.actions import ActionTokenizer
from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.data.vpt import count_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.sim import COMPOSITES, TASKS, make_env, make_expert
from prismatic_cab.sim import gui as G
from prismatic_cab.sim.experts import idle
from prismatic_cab.sim.recorder import record_episode
from prismatic_cab.sim.world import angle_to


def rollout(task, seed, steps=600, size=(64, 64)):
    env = make_env(task, seed=seed, render_size=size)
    expert = make_expert(env)
    for _ in range(steps):
        env.step(expert())
        if env.success_t[0] is not None:
            break
    return env


def test_tasks_cover_every_group():
    groups = {}
    for t in TASKS:
        groups.setdefault(t.split(":")[0], []).append(t)
    assert all(len(groups[g]) >= 4 for g in ("mine", "combat", "craft", "smelt"))


def test_interfaces_match_minestudio():
    env = make_env("mine:oak_log", seed=0, render_size=(224, 224))
    obs, info = env.reset(seed=0)
    assert obs["image"].shape == (224, 224, 3) and obs["image"].dtype == np.uint8
    for key in ("mine_block", "craft_item", "kill_entity", "pickup", "use_item", "inventory", "isGuiOpen", "health"):
        assert key in info
    out = env.step({**{k: 0 for k in ENV_BUTTON_KEYS}, "camera": np.array([1.0, -3.0])})
    assert len(out) == 5 and out[1] == 0.0 and out[2] is False


def test_decoded_policy_tokens_drive_the_env():
    env = make_env("mine:oak_log", seed=0, render_size=(64, 64))
    tok = ActionTokenizer()
    action = tok.decode(*tok.encode({"forward": 1, "camera": np.array([0.0, 7.0])}))
    yaw, pos = env.player.yaw, (env.player.x, env.player.z)
    env.step(action)
    assert env.player.yaw == pytest.approx((yaw + action["camera"][1]) % 360)
    assert action["camera"][1] == pytest.approx(7.244, abs=1e-3)  # the mu-law bin centre
    rad = np.radians(env.player.yaw)
    step = (0.12 * np.cos(rad), 0.12 * np.sin(rad))  # walking speed along the new heading
    assert np.hypot(env.player.x - pos[0], env.player.z - pos[1]) == pytest.approx(np.hypot(*step), abs=1e-9)


def test_same_seed_and_actions_give_identical_frames_and_infos():
    def run():
        env = make_env("combat:cow", seed=11, render_size=(96, 96))
        rng = np.random.default_rng(0)
        frames, infos = [], []
        for _ in range(60):
            a = idle() | {"forward": int(rng.random() < 0.6), "attack": int(rng.random() < 0.5),
                          "camera": rng.normal(0, 4, 2)}
            obs, *_, info = env.step(a)
            frames.append(obs["image"])
            infos.append(info)
        return frames, infos

    (fa, ia), (fb, ib) = run(), run()
    assert all(np.array_equal(a, b) for a, b in zip(fa, fb)) and ia == ib
    other = make_env("combat:cow", seed=12, render_size=(96, 96))
    same = make_env("combat:cow", seed=11, render_size=(96, 96))
    assert not np.array_equal(other.render_frame(), same.render_frame())


@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_and_keeps_acting_after_success(task):
    succeeded = 0
    for seed in range(3):
        env = rollout(task, seed)
        succeeded += env.success_t[0] is not None
    assert succeeded == 3
    expert = make_expert(env)
    for _ in range(400):  # post-boundary behaviour, then done
        env.step(expert())
        if expert.done:
            break
    assert expert.done and env.t > env.success_t[0] + 20


@pytest.mark.parametrize("pair", list(COMPOSITES))
def test_composites_with_an_oracle_switch(pair):
    env = make_env(list(pair), seed=2, render_size=(64, 64))
    expert = make_expert(env)
    for _ in range(1800):
        env.step(expert())
        if env.success_t[0] is not None:
            env.set_active(1)
        if env.success_t[1] is not None:
            break
    assert env.success_t[0] is not None and env.success_t[1] is not None
    assert env.success_t[0] < env.success_t[1]


def test_crafting_needs_the_cursor():
    env = make_env("craft:crafting_table", seed=0, render_size=(64, 64))
    env.step(idle() | {"inventory": 1})
    assert env.gui is not None and env.gui.screen == "inventory"
    env.step(idle() | {"attack": 1})  # clicking at the centre hits no button
    assert env.stats["craft_item"] == {} and env.player.inventory == {"oak_planks": 4}
    target = G.center(G.button_rect(2))  # crafting_table in the inventory screen
    for _ in range(60):
        x, y = env.gui.cursor
        env.step(idle() | {"camera": np.clip([(target[1] - y) * 0.15, (target[0] - x) * 0.15], -5, 5)})
    env.step(idle() | {"attack": 1})
    assert env.stats["craft_item"] == {"crafting_table": 1}
    assert env.player.inventory == {"crafting_table": 1}
    env.step(idle() | {"attack": 1})  # held, not a new click; and no planks left anyway
    env.step(idle())
    env.step(idle() | {"attack": 1})
    assert env.stats["craft_item"] == {"crafting_table": 1}


def test_death_drops_items_and_respawns_without_ending_the_episode():
    env = make_env("combat:zombie", seed=0, render_size=(64, 64))
    zombie = next(m for m in env.mobs if m.kind == "zombie")
    zombie.x, zombie.z = env.player.x + 0.8, env.player.z
    terminated = truncated = False
    for _ in range(200):
        zombie.x, zombie.z = env.player.x + 0.8, env.player.z  # stand still and let it hit
        _, _, terminated, truncated, info = env.step(idle())
        if env.deaths:
            break
    assert env.deaths == 1 and not terminated and not truncated
    assert info["health"] == 20 and info["inventory"] == {}
    assert any(i.item == "wooden_sword" for i in env.items)
    assert (env.player.x, env.player.z) == env.spawn


def test_mining_shows_progress_before_the_event():
    env = make_env("mine:dirt", seed=0, render_size=(128, 128))
    expert = make_expert(env)
    frames = []
    for _ in range(600):
        env.step(expert())
        frames.append((env.mining[1], env.render_frame()))
        if env.success_t[0] is not None:
            break
    cracking = [f for p, f in frames if p > 0]
    assert len(cracking) >= 3  # several visibly different frames before the block breaks
    assert not np.array_equal(cracking[0], cracking[-1])


def test_recorder_writes_the_vpt_format(tmp_path):
    info = record_episode("craft:stick", 4, tmp_path, "testbed/stick-0")
    lines = read_jsonl(tmp_path / "testbed/stick-0.jsonl")
    assert len(lines) == info["steps"] == count_frames(tmp_path / "testbed/stick-0.mp4")
    acts = jsonl_to_actions(lines)
    assert acts.gui_open.any() and (acts.keys[:, ENV_BUTTON_KEYS.index("inventory")] == 1).any()
    assert info["success"] and info["t_star"] is not None
    key = "minecraft.craft_item:minecraft.stick"
    assert lines[info["t_star"]]["stats"].get(key, 0) > lines[0]["stats"].get(key, 0)
    assert lines[info["t_star"] - 1]["stats"].get(key, 0) == lines[0]["stats"].get(key, 0)
    assert json.dumps(lines[0])  # plain json


def test_full_horizon_recording_keeps_the_episode_after_the_expert_is_done(tmp_path):
    """``full_horizon`` (issue 18's flag): the same episode, recorded on to max_steps instead of stopping when the
    expert is done, as a bank's expert episodes run; the lines up to the stop are the same."""
    from prismatic_cab.sim.demo_data import record_noisy_episode

    short = record_noisy_episode("mine:oak_log", 0, tmp_path, "short", noise=0.1, max_steps=160)
    full = record_noisy_episode("mine:oak_log", 0, tmp_path, "full", noise=0.1, max_steps=160,
                                full_horizon=True)
    assert short["success"] and short["steps"] < 160 and full["steps"] == 160 and full["t_star"] == short["t_star"]
    a, b = read_jsonl(tmp_path / "short.jsonl"), read_jsonl(tmp_path / "full.jsonl")
    assert a == b[:len(a)] and count_frames(tmp_path / "full.mp4") in (160, 161)


def _state(line: dict) -> dict:
    return {k: v for k, v in line.items() if k not in ("mouse", "keyboard", "hotbar")}


def test_intended_labels_keep_the_noised_episode_and_replace_only_the_noises_actions(tmp_path):
    """``labels="intended"`` (issue 18's DART-style flag): the same executed episode (every state field, the video),
    and on the lines where the noise acted the expert's own action for that state instead of the noise's."""
    from prismatic_cab.sim.demo_data import record_noisy_episode

    plain = record_noisy_episode("mine:oak_log", 3, tmp_path, "plain", noise=0.4, max_steps=150, full_horizon=True)
    meant = record_noisy_episode("mine:oak_log", 3, tmp_path, "meant", noise=0.4, max_steps=150, full_horizon=True,
                                 labels="intended")
    a, b = read_jsonl(tmp_path / "plain.jsonl"), read_jsonl(tmp_path / "meant.jsonl")
    assert plain["t_star"] == meant["t_star"] and [_state(x) for x in a] == [_state(x) for x in b]
    assert (tmp_path / "plain.mp4").read_bytes() == (tmp_path / "meant.mp4").read_bytes()
    # the same loop by hand: the intended action is the executed one whenever the noise did not act
    env = make_env("mine:oak_log", seed=3, render_size=(640, 360), max_steps=150, draw_cursor=False)
    expert = make_expert(env, seed=3 + 7919, noise=0.4)
    acted, tok = [], ActionTokenizer()
    for _ in range(150):
        intended, action = expert.intended_action(), expert()
        acted.append(expert.noise.acted)
        if not expert.noise.acted:
            assert tok.encode(intended) == tok.encode(action)
        env.step(action)
    # what each line says was pressed and moved (newKeys / newButtons follow the written stream, as in the format)
    held = lambda x: (x["mouse"]["buttons"], x["keyboard"]["keys"], x["mouse"]["dx"], x["mouse"]["dy"], x["hotbar"])  # noqa: E731
    differs = [held(x) != held(y) for x, y in zip(a, b)]
    assert 10 < sum(acted) < 150 and any(differs)
    assert not any(d and not n for d, n in zip(differs, acted))           # only lines the noise acted on changed
    with pytest.raises(ValueError, match="labels: expected one of"):
        record_noisy_episode("mine:oak_log", 3, tmp_path, "x", noise=0.4, max_steps=5, labels="clean")


def test_the_configs_accept_exactly_the_simulators_views_and_labels():
    """The CLI configs check choices without importing the simulator; their tuples must be the simulator's."""
    from prismatic_cab.conf.scripts import EXPERT_VIEWS, RECORDING_LABELS
    from prismatic_cab.sim.demo_data import LABELS
    from prismatic_cab.sim.experts.base import VIEWS

    assert EXPERT_VIEWS == VIEWS and RECORDING_LABELS == LABELS


def test_steady_labels_drop_the_motion_jitter_and_keep_the_episode(tmp_path):
    """``labels="steady"`` (issue 18's flag): the same executed episode, every line's keys the executed ones, and
    every line's camera the one the expert meant -- an observable expert's search turn is exactly ``SEARCH_TURN``
    on the labels while the executed turns carry its N(0, 1.2)-degree jitter."""
    from prismatic_cab.sim.demo_data import record_noisy_episode
    from prismatic_cab.sim.experts.base import SEARCH_TURN

    kw = dict(noise=0.0, max_steps=120, full_horizon=True, view="observable")
    plain = record_noisy_episode("combat:cow", 6, tmp_path, "plain", **kw)   # seed 6: the cow starts out of view
    steady = record_noisy_episode("combat:cow", 6, tmp_path, "steady", labels="steady", **kw)
    a, b = read_jsonl(tmp_path / "plain.jsonl"), read_jsonl(tmp_path / "steady.jsonl")
    assert plain["t_star"] == steady["t_star"] and [_state(x) for x in a] == [_state(x) for x in b]
    assert (tmp_path / "plain.mp4").read_bytes() == (tmp_path / "steady.mp4").read_bytes()
    executed, meant = jsonl_to_actions(a), jsonl_to_actions(b)
    assert (executed.keys == meant.keys).all()
    searches = np.abs(meant.camera[:, 1] - SEARCH_TURN) < 0.05   # the lines store float pixels
    assert searches.sum() > 10 and (np.abs(executed.camera[searches, 1] - SEARCH_TURN) > 0.05).mean() > 0.8
    # the hand loop: a steady label is the intended action with the jitter dropped; the rng stream is untouched
    env = make_env("combat:cow", seed=6, render_size=(640, 360), max_steps=120, draw_cursor=False)
    expert = make_expert(env, seed=6 + 7919, noise=0.0, view="observable")
    for _ in range(40):
        meant_now, action = expert.intended_action(steady=True), expert()
        keys = [k for k in action if k != "camera"]
        assert [meant_now[k] for k in keys] == [action[k] for k in keys]
        env.step(action)
    # a function of the state: in the crafting GUI, an expert whose rng is elsewhere means the same cursor move
    env = make_env("craft:crafting_table", seed=2, render_size=(640, 360), max_steps=120, draw_cursor=False)
    expert, moved = make_expert(env, seed=2, noise=0.0), 0
    for _ in range(120):
        other = copy.deepcopy(expert, memo={id(env): env})
        other.rng.random(7)
        mine, theirs = expert.intended_action(steady=True)["camera"], other.intended_action(steady=True)["camera"]
        if env.gui is not None and mine.any() and theirs.any():
            moved += 1
            assert np.array_equal(mine, theirs)
        env.step(expert())
    assert moved > 5


def test_an_observable_expert_acts_only_on_what_the_frames_show():
    """``view="observable"`` (issue 18's flag): while no cow is in the field of view the expert turns one way and does
    not walk, and while the cow is in the crosshair it holds attack (the privileged one times it by the unseen
    cooldown); it still completes the task. The privileged expert turns toward the unseen cow both ways."""
    from prismatic_cab.sim.experts.base import IN_VIEW, SEARCH_TURN

    def rollout(view: str, seed: int):
        env = make_env("combat:cow", seed=seed, render_size=(64, 36), max_steps=600, draw_cursor=False)
        expert = make_expert(env, seed=seed, view=view)
        unseen, aimed = [], []
        for _ in range(600):
            p = env.player
            hidden = all(abs(angle_to(p.x, p.z, p.yaw, m.x, m.z)) > IN_VIEW for m in env.mobs if m.kind == "cow")
            mob = env._target()[0]
            in_crosshair = mob is not None and mob.kind == "cow"
            a = expert()
            if hidden and a["camera"][1] != 0:
                unseen.append((float(a["camera"][1]), int(a["forward"])))
            if in_crosshair and a["camera"].any():   # not a hesitation step
                aimed.append(int(a["attack"]))
            env.step(a)
            if env.success_t[0] is not None:
                break
        return unseen, aimed, env

    searched, held, privileged, timed = [], [], [], []
    for seed in (6, 9, 10):   # seeds whose cow starts out of view
        unseen, aimed, env = rollout("observable", seed)
        assert env.success_t[0] is not None, seed
        searched, held = searched + unseen, held + aimed
        unseen, aimed, _ = rollout("privileged", seed)
        privileged, timed = privileged + unseen, timed + aimed
    assert len(searched) > 20 and all(yaw > SEARCH_TURN - 5 and not fwd for yaw, fwd in searched)
    assert any(yaw < 0 for yaw, _ in privileged) and any(yaw > 0 for yaw, _ in privileged)
    assert len(held) > 5 and all(held) and 0 < sum(timed) < len(timed)
    # a target in view is preferred to a nearer one behind (mobs and blocks share ``candidates``)
    env = make_env("combat:cow", seed=1, render_size=(64, 36))
    p, rad = env.player, math.radians(env.player.yaw)
    ahead = (p.x + 5 * math.cos(rad), p.z + 5 * math.sin(rad))
    behind = (p.x - 2 * math.cos(rad), p.z - 2 * math.sin(rad))
    assert make_expert(env, view="observable").nearest([behind, ahead], lambda q: q) == ahead
    assert make_expert(env, view="privileged").nearest([behind, ahead], lambda q: q) == behind
    with pytest.raises(ValueError, match="view: expected one of"):
        make_expert(make_env("combat:cow", seed=1), view="oracle")
