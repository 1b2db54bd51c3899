"""Testbed coverage (issue 10): every registry task and composite playable, tool tiers, hostile mobs, noise knob.

The expert-solves-every-task check (3 seeds each) and the oracle-switch check of every composite
live in ``test_sim.py``; this file covers what the new tasks add. Render sizes are tiny wherever
frames are not under test.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from prismatic_cab.conf.data import BuildShardsConfig
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.tasks import COMPOSITES as REGISTRY_COMPOSITES
from prismatic_cab.data.tasks import TASKS as REGISTRY
from prismatic_cab.sim import COMPOSITES, TASKS, make_env, make_expert
from prismatic_cab.sim.experts import ExpertNoise, idle
from prismatic_cab.sim.items import BLOCK_ID
from prismatic_cab.sim.mobs import FUSE_STEPS
from prismatic_cab.sim.tasks import SIM_TASKS, SINGLE_TASKS

#: tasks the testbed had before issue 10
OLD = {"mine:oak_log", "mine:stone", "mine:coal_ore", "mine:iron_ore", "mine:dirt", "mine:sand", "combat:cow",
       "combat:pig", "combat:sheep", "combat:chicken", "combat:zombie", "craft:oak_planks", "craft:stick",
       "craft:crafting_table", "craft:wooden_pickaxe", "craft:stone_pickaxe", "craft:furnace", "smelt:iron_ingot",
       "smelt:charcoal", "smelt:glass", "smelt:cooked_beef"}
NEW = [t for t in TASKS if t not in OLD]
SIZE = (32, 32)


def test_every_registry_task_and_composite_is_playable_with_documented_cues():
    assert set(TASKS) == set(REGISTRY) and len(SINGLE_TASKS) == 32
    assert set(COMPOSITES) == set(REGISTRY_COMPOSITES) and len(COMPOSITES) == 18
    for group in ("craft", "combat", "mine", "smelt"):
        assert sum(t.startswith(group) for t in SINGLE_TASKS) == 8
    for task in TASKS:
        cues = SIM_TASKS[task].cues
        assert cues.anticipatory and cues.confirmatory, task


@pytest.mark.parametrize("task", NEW)
def test_new_task_is_not_solved_by_doing_nothing(task):
    env = make_env(task, seed=1, render_size=SIZE)
    for _ in range(env.max_steps):
        env.step(idle())
    assert env.success_t == [None]


def _frames_and_infos(task, seed, steps=90):
    env = make_env(task, seed=seed, render_size=(48, 48))
    expert = make_expert(env, noise=0.2)  # noise exercises more of the dynamics
    frames, infos = [], []
    for _ in range(steps):
        obs, *_, info = env.step(expert())
        frames.append(obs["image"])
        infos.append(info)
    return frames, infos


@pytest.mark.parametrize("task", ["combat:skeleton", "combat:creeper", "mine:obsidian", "smelt:cooked_chicken"])
def test_same_seed_gives_the_same_episode(task):
    (fa, ia), (fb, ib) = _frames_and_infos(task, 5), _frames_and_infos(task, 5)
    assert all(np.array_equal(a, b) for a, b in zip(fa, fb)) and ia == ib
    fc, _ = _frames_and_infos(task, 6, steps=1)
    assert not np.array_equal(fa[0], fc[0])


def _mine_one(task, inventory, block):
    """Mine the nearest ``block`` with the given inventory; (mine_block stat, what dropped, grid emptied)."""
    env = make_env(task, seed=0, render_size=SIZE)
    env.player.inventory = dict(inventory)
    cells = np.argwhere(env.grid == BLOCK_ID[block])
    i, j = (int(v) for v in cells[0])
    env.player.x, env.player.z = i + 0.5 - 1.5, j + 0.5  # stand west of it, looking east
    env.player.yaw = 0.0
    if env.grid[i - 1, j] or env.grid[i - 2, j]:
        env.grid[i - 1, j] = env.grid[i - 2, j] = 0
    for _ in range(400):
        env.step(idle() | {"attack": 1})
        if env.grid[i, j] == 0:
            break
    return env.stats["mine_block"].get(block, 0), [it.item for it in env.items], env.grid[i, j] == 0


@pytest.mark.parametrize("task, block, weak, right", [
    ("mine:diamond_ore", "diamond_ore", "stone_pickaxe", "iron_pickaxe"),
    ("mine:obsidian", "obsidian", "iron_pickaxe", "diamond_pickaxe"),
    ("mine:iron_ore", "iron_ore", "wooden_pickaxe", "stone_pickaxe"),
])
def test_tool_tiers_the_right_pickaxe_or_no_drop_and_no_stat(task, block, weak, right):
    stat, drops, broken = _mine_one(task, {weak: 1}, block)
    assert broken and stat == 0 and drops == []
    stat, drops, broken = _mine_one(task, {right: 1}, block)
    assert broken and stat == 1 and drops == [{"diamond_ore": "diamond"}.get(block, block)]


def _place(env, kind, dx, dz=0.0):
    mob = next(m for m in env.mobs if m.kind == kind)
    p = env.player
    for i in range(1, 25):  # clear a corridor east of the player
        for j in (-1, 0, 1):
            x, z = int(p.x) + i, int(p.z) + j
            if 0 < x < env.grid.shape[0] - 1:
                env.grid[x, z] = 0
    mob.x, mob.z = p.x + dx, p.z + dz
    return mob


def test_skeleton_arrows_fly_hurt_and_kill_then_the_player_respawns():
    env = make_env("combat:skeleton", seed=0, render_size=(64, 64))
    env.player.x, env.player.z = 5.5, 12.5
    skeleton = _place(env, "skeleton", 6.0)
    seen_arrow, health = False, [env.player.health]
    for _ in range(600):
        skeleton.x, skeleton.z = env.player.x + 6.0, env.player.z  # hold it in range, in sight
        *_, terminated, truncated, info = env.step(idle())
        seen_arrow |= bool(env.arrows)
        health.append(info["health"])
        if env.deaths:
            break
    assert seen_arrow and info["arrow_hits"] >= 3 and min(health[:-1]) < 20
    assert env.deaths == 1 and not terminated and not truncated
    assert info["health"] == 20 and info["inventory"] == {} and (env.player.x, env.player.z) == env.spawn
    assert any(it.item == "iron_sword" for it in env.items)  # dropped where the player died
    assert env.stats["kill_entity"] == {}


def test_creeper_fuse_flashes_then_explodes_hurting_the_player_and_breaking_blocks():
    env = make_env("combat:creeper", seed=0, render_size=(96, 96))
    env.player.x, env.player.z, env.player.yaw = 5.5, 12.5, 0.0
    creeper = _place(env, "creeper", 1.5)
    env.grid[int(creeper.x), int(creeper.z) + 1] = BLOCK_ID["dirt"]
    before = env.render_frame()
    frames = []
    while len(frames) < FUSE_STEPS + 5:
        creeper.x, creeper.z = env.player.x + 1.5, env.player.z
        _, _, _, _, info = env.step(idle())
        frames.append(env.render_frame())
        if info["explosions"]:
            break
    assert info["explosions"] == 1 and len(frames) == FUSE_STEPS  # the full fuse, then the blast
    assert creeper not in env.mobs and env.stats["kill_entity"] == {}
    assert 20 - 18 <= info["health"] < 20 - 5  # 18 at the centre, falling off with distance
    assert env.grid[int(creeper.x), int(creeper.z) + 1] == 0  # the dirt next to it is gone
    assert any(not np.array_equal(before, f) for f in frames[:FUSE_STEPS // 2])  # the fuse flash is visible


def test_creeper_explosion_at_low_health_kills_and_the_episode_goes_on():
    env = make_env("combat:creeper", seed=0, render_size=SIZE)
    env.player.x, env.player.z = 5.5, 12.5
    creeper = _place(env, "creeper", 0.8)
    env.player.health = 6
    for _ in range(FUSE_STEPS + 5):
        creeper.x, creeper.z = env.player.x + 0.8, env.player.z
        *_, terminated, truncated, info = env.step(idle())
        if env.deaths:
            break
    assert env.deaths == 1 and info["health"] == 20 and not terminated and not truncated


def test_spider_bites():
    env = make_env("combat:spider", seed=0, render_size=SIZE)
    env.player.x, env.player.z = 5.5, 12.5
    spider = _place(env, "spider", 0.8)
    for _ in range(25):
        spider.x, spider.z = env.player.x + 0.8, env.player.z
        env.step(idle())
    assert env.player.health == 20 - 2 * 2  # two bites of 2, 20 steps apart


def test_subtask_success_is_tracked_whatever_the_active_instruction():
    env = make_env(["craft:stick", "craft:torch"], seed=3, render_size=SIZE)
    env.set_active(1)  # the torch is active from the start; making it needs a stick first
    expert = make_expert(env)
    for _ in range(600):
        env.step(expert())
        if env.success_t[1] is not None:
            break
    assert env.success_t[0] is not None and env.success_t[0] < env.success_t[1]
    assert env._info()["subtask_success"] == env.success_t


def test_noise_knob():
    def actions(**kw):
        env = make_env("mine:stone", seed=4, render_size=SIZE)
        expert = make_expert(env, seed=9, **kw)
        out = []
        for _ in range(120):
            a = expert()
            env.step(a)
            out.append({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in a.items()})
        return out, expert

    base, _ = actions()
    assert actions(noise=0.0)[0] == base and actions(noise=ExpertNoise())[0] == base
    noisy, expert = actions(noise=0.5)
    assert noisy != base and expert.noise.random_actions > 30
    _, expert = actions(noise=ExpertNoise(random_action_prob=0.0, wander_prob=0.2, wander_steps=(5, 6)))
    assert expert.noise.wander_spells >= 3 and expert.noise.random_actions == 0
    for bad, field in [(1.5, "noise"), (-0.1, "noise")]:
        with pytest.raises(ValueError, match=field):
            actions(noise=bad)
    with pytest.raises(ValueError, match="random_action_prob"):
        ExpertNoise(random_action_prob=2.0)
    with pytest.raises(ValueError, match="wander_steps"):
        ExpertNoise(wander_steps=(10, 5))
    with pytest.raises(TypeError, match="noise"):
        actions(noise="0.1")


def test_high_noise_makes_some_episodes_fail():
    outcomes = []
    for seed in range(4):
        env = make_env("mine:obsidian", seed=seed, render_size=SIZE)
        expert = make_expert(env, noise=0.5)
        for _ in range(env.max_steps):
            env.step(expert())
            if env.success_t[0] is not None:
                break
        outcomes.append(env.success_t[0] is not None)
    assert not all(outcomes)


def test_pipeline_finds_exactly_the_ground_truth_of_new_tasks(tmp_path):
    from prismatic_cab.sim.demo_data import make_demo_recordings

    tasks = ["combat:skeleton", "mine:diamond_ore", "craft:iron_pickaxe", "smelt:cooked_chicken"]
    truth = make_demo_recordings(tmp_path / "rec", tasks, 1, seed=2)
    manifest = build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "out"),
                                              dev_fraction=0.0, test_fraction=0.0), progress=False)
    found = sorted((e["recording"], e["task"], e["t_star"]) for e in manifest["events"])
    assert found == sorted(tuple(e) for e in truth["events"])
    assert all(ep["success"] for ep in truth["episodes"])
    assert {e[1] for e in truth["events"]} >= set(tasks)
    on_disk = json.loads((tmp_path / "rec" / "ground_truth.json").read_text())
    assert on_disk["events"] == truth["events"] and math.isfinite(len(on_disk["episodes"]))


def test_eval_experts_runs_singles_and_composites_with_an_oracle_switch(capsys, monkeypatch):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "vla_scripts" / "eval_experts.py"
    spec = importlib.util.spec_from_file_location("eval_experts", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "eval_experts", module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    report = module.main(["--seeds", "2", "--tasks", "[craft:torch]", "--composites", "[craft:stick>craft:torch]",
                          "--noise", "0.05"])
    assert set(report) == {"craft:torch", "craft:stick>craft:torch"}
    assert report["craft:stick>craft:torch"]["horizon"] == 1800
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["noise"] == 0.05
    with pytest.raises(ValueError, match="composites"):
        module.main(["--seeds", "1", "--tasks", "[]", "--composites", "[craft:torch>craft:stick]"])


def test_renderer_sees_the_corners_of_the_arena_from_anywhere():
    """Wide-angle rays from next to the border reach far into the padding (regression: an index overflow)."""
    env = make_env("mine:oak_log", seed=0, render_size=(224, 224))
    for x, z in [(1.26, 1.26), (24.74, 24.74), (1.26, 24.74), (24.74, 1.26), (13.0, 13.0)]:
        for yaw in [0.0, 90.0, 180.0, 270.0, *np.arange(3.75, 360, 15)]:
            env.player.x, env.player.z, env.player.yaw = x, z, float(yaw)
            frame = env.render_frame()
            assert frame.shape == (224, 224, 3)


def test_use_on_the_step_that_breaks_the_block_is_harmless():
    """attack + use together (random actions do this): the block the attack breaks is not used afterwards."""
    env = make_env("mine:dirt", seed=0, render_size=SIZE)
    cells = np.argwhere(env.grid == BLOCK_ID["dirt"])
    i, j = (int(v) for v in cells[0])
    env.player.x, env.player.z, env.player.yaw = i - 1.0, j + 0.5, 0.0
    env.grid[i - 1, j] = env.grid[i - 2, j] = 0
    for k in range(12):  # dirt breaks on the 6th attack step, k = 5, when use is pressed too
        env.step(idle() | {"attack": 1, "use": k % 2})
        if env.grid[i, j] == 0:
            break
    assert k == 5 and env.stats["mine_block"]["dirt"] == 1 and env.gui is None
