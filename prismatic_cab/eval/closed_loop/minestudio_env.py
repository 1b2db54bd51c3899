"""``EvalEnv`` on MineStudio's ``MinecraftSim`` (the real game): E2 on Minecraft with the same runner.

MineStudio is an optional extra, imported only when an episode starts (it pins CUDA torch and
numpy<2, downloads its engine on first use behind an ``input()`` prompt, and needs Java 8 and
xvfb), so nothing here runs on the CPU lab machines; the tests exercise the adapter against
MineStudio's classes where they import and skip cleanly elsewhere.

Task configs follow JarvisVLA's: the task-critical initial conditions of the testbed task
(``prismatic_cab.sim.tasks``: inventory, workstations next to the spawn, mobs) become
``InitInventoryCallback`` / ``CommandsCallback`` (``/setblock``) / ``SummonMobsCallback``, and success
is the task's stat increasing over its value at reset (``info[stat_type][item]``, cumulative, as
the VPT recorder counts it). Death does not end an episode (MineStudio respawns).

Launch on a machine that has it (Linux, JDK 8, xvfb; see README "E2 on Minecraft"):
``pip install --no-deps minestudio`` plus its runtime pieces in a separate environment, accept the
engine download once interactively (``python -m minestudio.simulator.entry``), then run
``vla_scripts/evaluate.py --mode e2 --env minestudio ...``.
"""

from __future__ import annotations

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.data.tasks import get_task
from prismatic_cab.eval.closed_loop.envs import Frame, horizon_for

#: MineStudio's env-action keys we never press (the policy's vocabulary has no such buttons)
_UNUSED_KEYS = ("ESC", "swapHands", "pickItem")


def task_callbacks_spec(tasks: tuple[str, ...]) -> dict:
    """The JarvisVLA-style initial conditions of a (composite) task, as plain data."""
    from prismatic_cab.sim.tasks import resolve

    _, spec = resolve(list(tasks) if len(tasks) > 1 else tasks[0])
    inventory = [{"slot": i, "type": item, "quantity": int(n)} for i, (item, n) in enumerate(spec.inventory.items())]
    commands = [f"/setblock ~{1 + i} ~ ~ minecraft:{station}" for i, station in enumerate(spec.stations)]
    mobs = [{"name": name, "number": int(n), "range_x": [-8, 8], "range_z": [-8, 8]} for name, n in spec.mobs.items()]
    return {"inventory": inventory, "commands": commands, "mobs": mobs}


def stat_count(info: dict, task: str) -> int:
    t = get_task(task)
    return int(info.get(t.stat_type, {}).get(t.stat_item, 0))


def to_minestudio_action(action: dict) -> dict:
    out = {k: int(np.asarray(action.get(k, 0)).item() != 0) for k in ENV_BUTTON_KEYS}
    out.update({k: 0 for k in _UNUSED_KEYS})
    out["camera"] = np.asarray(action.get("camera", (0.0, 0.0)), dtype=np.float32)
    return out


class MineStudioEnv:
    """``EvalEnv`` protocol over ``minestudio.simulator.MinecraftSim`` (action_type='env', 640x360)."""

    def __init__(self, tasks: tuple[str, ...], max_steps: int | None = None, engine_draws_cursor: bool = True,
                 sim_kwargs: dict | None = None) -> None:
        self.tasks = tuple(tasks)
        self.max_steps = max_steps or horizon_for(self.tasks)
        self.engine_draws_cursor = engine_draws_cursor  # the game renders its GUI cursor (VPT videos do not)
        self.sim_kwargs = dict(sim_kwargs or {})
        self.sim = None
        self._active = 0

    def make_sim(self, seed: int):
        from minestudio.simulator import MinecraftSim
        from minestudio.simulator.callbacks import CommandsCallback, InitInventoryCallback, SummonMobsCallback

        spec = task_callbacks_spec(self.tasks)
        callbacks = [InitInventoryCallback(spec["inventory"])]
        if spec["commands"]:
            callbacks.append(CommandsCallback(spec["commands"]))
        if spec["mobs"]:
            callbacks.append(SummonMobsCallback(spec["mobs"]))
        return MinecraftSim(action_type="env", obs_size=(640, 360), render_size=(640, 360), seed=int(seed),
                            callbacks=callbacks, **self.sim_kwargs)

    def reset(self, seed: int) -> Frame:
        if self.sim is not None:
            self.sim.close()
        self.sim = self.make_sim(seed)
        obs, info = self.sim.reset()
        self._active, self._t = 0, 0
        self._start = [stat_count(info, t) for t in self.tasks]
        self._first: list[int | None] = [None] * len(self.tasks)
        return self._frame(obs, info)

    def step(self, action: dict) -> Frame:
        obs, _, _, _, info = self.sim.step(to_minestudio_action(action))
        for i, task in enumerate(self.tasks):
            if self._first[i] is None and stat_count(info, task) > self._start[i]:
                self._first[i] = self._t
        self._t += 1
        return self._frame(obs, info)

    def set_active(self, index: int) -> None:
        self._active = int(np.clip(index, 0, len(self.tasks) - 1))

    @property
    def active(self) -> int:
        return self._active

    @property
    def first_success(self) -> list[int | None]:
        return list(self._first)

    def close(self, keep: bool = True) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    def _frame(self, obs: dict, info: dict) -> Frame:
        image = np.asarray(obs["image"], dtype=np.uint8)
        if image.shape != (360, 640, 3):
            raise ValueError(f"MineStudio observation {image.shape}: expected (360, 640, 3) (obs_size=(640, 360))")
        gui = bool(info.get("isGuiOpen", False)) and not self.engine_draws_cursor
        return Frame(image, gui, (640.0, 360.0))
