"""The MineStudio adapter: task configs, action mapping and success tracking (the game itself cannot run here)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from prismatic_cab.eval.closed_loop.minestudio_env import MineStudioEnv, task_callbacks_spec, to_minestudio_action


def test_composite_initial_conditions_and_actions():
    spec = task_callbacks_spec(("mine:iron_ore", "smelt:iron_ingot"))
    items = {e["type"] for e in spec["inventory"]}
    assert "stone_pickaxe" in items  # the tool tier the first subtask needs
    assert any("furnace" in c for c in spec["commands"])  # the workstation of the second
    action = to_minestudio_action({"forward": 1, "attack": np.array(1), "camera": [1.5, -2.0]})
    assert action["forward"] == 1 and action["attack"] == 1 and action["jump"] == 0 and action["ESC"] == 0
    assert action["camera"].dtype == np.float32 and action["camera"].tolist() == [1.5, -2.0]


class _FakeSim:
    """MinecraftSim's reset/step/close contract with cumulative stats (what the adapter reads)."""

    def __init__(self):
        self.t = 0

    def reset(self):
        return {"image": np.zeros((360, 640, 3), np.uint8)}, {"mine_block": {"oak_log": 2}, "isGuiOpen": False}

    def step(self, action):
        self.t += 1
        logs = 2 + (self.t >= 5)
        crafted = int(self.t >= 9)
        info = {"mine_block": {"oak_log": logs}, "craft_item": {"crafting_table": crafted}, "isGuiOpen": self.t > 6}
        return {"image": np.zeros((360, 640, 3), np.uint8)}, 0.0, False, False, info

    def close(self):
        pass


def test_success_is_the_stat_rising_over_its_reset_value(monkeypatch):
    env = MineStudioEnv(("mine:oak_log", "craft:crafting_table"), engine_draws_cursor=False)
    monkeypatch.setattr(env, "make_sim", lambda seed: _FakeSim())
    frame = env.reset(3)
    assert env.first_success == [None, None] and not frame.gui_open
    for _ in range(12):
        frame = env.step({"forward": 1})
    assert env.first_success == [4, 8]  # 0-based step whose action raised the counter (2 at reset does not count)
    assert frame.gui_open
    env.set_active(5)
    assert env.active == 1


@pytest.mark.skipif(importlib.util.find_spec("minestudio") is None, reason="MineStudio is not installed (optional)")
def test_callbacks_build_with_minestudio_classes():
    from minestudio.simulator.callbacks import CommandsCallback, InitInventoryCallback, SummonMobsCallback

    spec = task_callbacks_spec(("combat:cow", "smelt:cooked_beef"))
    InitInventoryCallback(spec["inventory"])
    CommandsCallback(spec["commands"])
    SummonMobsCallback(spec["mobs"])
