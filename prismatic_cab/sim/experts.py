"""Scripted, noisy, human-like experts for every testbed task (they read privileged env state).

They walk and turn with bounded, jittery camera moves, hesitate, dig through blocks in the way,
steer the GUI cursor onto buttons and click, wait at furnaces, pick dropped items up when the
next subtask needs them, and keep acting for a while after the last success so recordings hold
post-boundary behaviour. An expert follows ``env.active`` (set by the caller or a switcher).
"""

from __future__ import annotations

import math

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.sim import gui as G
from prismatic_cab.sim.items import BLOCK_ID, RECIPE_BY_OUTPUT
from prismatic_cab.sim.world import angle_to

MAX_TURN = 9.5     # degrees per step (inside the mu-law camera range)
MAX_CURSOR = 4.0   # degrees (x 6.7 px) per step when steering the GUI cursor


def idle() -> dict:
    a = {k: 0 for k in ENV_BUTTON_KEYS}
    a["camera"] = np.zeros(2)
    return a


def recipe_chain(target: str, inventory: dict[str, int]) -> list[str]:
    """Recipes to click, in order, to make ``target`` from what is (or will be) in the inventory."""
    inv, chain = dict(inventory), []

    def need(item: str, n: int) -> None:
        while inv.get(item, 0) < n:
            recipe = RECIPE_BY_OUTPUT.get(item)
            if recipe is None:
                return
            for ingredient, m in recipe.inputs:
                need(ingredient, m)
            for ingredient, m in recipe.inputs:
                inv[ingredient] = inv.get(ingredient, 0) - m
            inv[item] = inv.get(item, 0) + recipe.count
            chain.append(item)

    need(target, inv.get(target, 0) + 1)
    return chain


class Expert:
    def __init__(self, env, seed: int | None = None, post_steps: tuple[int, int] = (30, 90)) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed if seed is not None else env._seed + 7919)
        self.post_range = post_steps
        self.post_left: int | None = None
        self.pause = 0
        self.stuck, self.last_pos, self.unstick = 0, None, 0
        self.click_phase = 0
        self.done = False

    # --- helpers ---------------------------------------------------------------------------------
    def _turn(self, a: dict, want_yaw_delta: float, want_pitch: float = 10.0) -> None:
        p = self.env.player
        yaw = float(np.clip(want_yaw_delta + self.rng.normal(0, 1.2), -MAX_TURN, MAX_TURN))
        pitch = float(np.clip((want_pitch - p.pitch) * 0.3 + self.rng.normal(0, 0.6), -MAX_TURN, MAX_TURN))
        a["camera"] = np.array([pitch, yaw])

    def _go(self, a: dict, tx: float, tz: float, stop: float) -> bool:
        """Turn toward (tx, tz) and walk until within ``stop``; True once there and facing it."""
        p = self.env.player
        delta = angle_to(p.x, p.z, p.yaw, tx, tz)
        dist = math.hypot(tx - p.x, tz - p.z)
        self._turn(a, delta)
        if self.unstick > 0:  # sidestep out of a corner
            self.unstick -= 1
            a["left" if self.unstick % 16 < 8 else "right"] = 1
            a["forward"] = int(self.rng.random() < 0.5)
            return False
        if dist > stop and abs(delta) < 30:
            a["forward"] = 1
            a["sprint"] = int(dist > 6 and self.rng.random() < 0.5)
            pos = (round(p.x, 2), round(p.z, 2))
            self.stuck = self.stuck + 1 if pos == self.last_pos else 0
            self.last_pos = pos
            if self.stuck > 8:
                self.unstick, self.stuck = 16, 0
        if self.rng.random() < 0.01:
            a["jump"] = 1
        return dist <= stop and abs(delta) < 12

    def _nearest_block(self, name: str):
        p, grid = self.env.player, self.env.grid
        cells = np.argwhere(grid == BLOCK_ID[name])
        if not len(cells):
            return None
        d = np.hypot(cells[:, 0] + 0.5 - p.x, cells[:, 1] + 0.5 - p.z)
        return tuple(int(v) for v in cells[int(d.argmin())])

    def _click_at(self, a: dict, rect) -> bool:
        """Steer the cursor into ``rect`` and click once; True on the step the click is sent."""
        cx, cy = G.center(rect)
        x, y = self.env.gui.cursor
        if self.click_phase == 1:  # release after a click
            self.click_phase = 0
            return False
        if G.inside((rect[0] + 6, rect[1] + 6, rect[2] - 6, rect[3] - 6), x, y):
            a["attack"] = 1
            self.click_phase = 1
            return True
        if self.rng.random() < 0.15:  # reading the screen
            return False
        dx = float(np.clip((cx - x) * 0.15 * self.rng.uniform(0.3, 0.7) + self.rng.normal(0, 0.4), -MAX_CURSOR,
                           MAX_CURSOR))
        dy = float(np.clip((cy - y) * 0.15 * self.rng.uniform(0.3, 0.7) + self.rng.normal(0, 0.4), -MAX_CURSOR,
                           MAX_CURSOR))
        a["camera"] = np.array([dy, dx])
        return False

    # --- policy ----------------------------------------------------------------------------------
    def __call__(self, obs=None, info=None) -> dict:
        a = idle()
        env = self.env
        if self.pause > 0:
            self.pause -= 1
            return a
        if self.rng.random() < 0.015:  # human hesitation
            self.pause = int(self.rng.integers(2, 8))
        if all(t is not None for t in env.success_t[: env.active + 1]) and env.active == len(env.subtasks) - 1:
            return self._after_success(a)
        task = env.subtasks[env.active].task
        if task.group in ("craft", "smelt") and env.items and env.gui is None:
            self._collect_drops(a)  # the previous subtask's drop is this one's ingredient
            return a
        if task.group == "mine":
            self._mine(a, task.target)
        elif task.group == "combat":
            self._combat(a, task.target)
        elif task.group == "craft":
            self._craft(a, task.target)
        else:
            self._smelt(a, task.target)
        if env.success_t[env.active] is not None and env.active < len(env.subtasks) - 1 and env.gui is None:
            self._collect_drops(a)
        return a

    def _after_success(self, a: dict) -> dict:
        if self.post_left is None:
            self.post_left = int(self.rng.integers(*self.post_range))
        self.post_left -= 1
        if self.post_left <= 0:
            self.done = True
        env = self.env
        if env.gui is not None and self.rng.random() < 0.3:
            a["inventory"] = int(not env.prev["inventory"])  # close the screen
            return a
        if env.gui is None:  # look around, drift, pick up what was dropped
            if env.items:
                it = env.items[0]
                self._go(a, it.x, it.z, 0.5)
            else:
                self._turn(a, self.rng.normal(0, 6))
                a["forward"] = int(self.rng.random() < 0.4)
        return a

    def _collect_drops(self, a: dict) -> None:
        if self.env.items:
            it = min(self.env.items, key=lambda i: math.hypot(i.x - self.env.player.x, i.z - self.env.player.z))
            for k in ("attack", "forward"):
                a[k] = 0
            self._go(a, it.x, it.z, 0.3)

    def _mine(self, a: dict, target: str) -> None:
        env = self.env
        cell = self._nearest_block(target)
        if cell is None:
            return
        mob, looking_at = env._target()
        if looking_at is not None and mob is None and math.hypot(looking_at[0] + 0.5 - env.player.x,
                                                                 looking_at[1] + 0.5 - env.player.z) < 3.2:
            if looking_at == cell or self.rng.random() < 0.97:  # dig through what is in the way, too
                self._turn(a, self.rng.normal(0, 0.4))
                a["attack"] = 1
                return
        self._go(a, cell[0] + 0.5, cell[1] + 0.5, 2.2)

    def _combat(self, a: dict, target: str) -> None:
        env = self.env
        mobs = [m for m in env.mobs if m.kind == target]
        if not mobs:
            return
        p = env.player
        mob = min(mobs, key=lambda m: math.hypot(m.x - p.x, m.z - p.z))
        facing = self._go(a, mob.x, mob.z, 1.6)
        hit_mob, block = env._target()
        dist = math.hypot(mob.x - p.x, mob.z - p.z)
        if hit_mob is mob or (facing and dist < 3.0 and block is None):
            a["attack"] = int(env.attack_cooldown == 0 and self.rng.random() < 0.8)
        elif block is not None and dist < 3.5 and abs(angle_to(p.x, p.z, p.yaw, mob.x, mob.z)) < 15:
            a["attack"] = 1  # a block between us: dig through it
            a["forward"] = 0

    def _open(self, a: dict, station: str | None) -> None:
        """Open the inventory (no station) or walk to the station and use it."""
        env = self.env
        if env.gui is not None:
            a["inventory"] = int(not env.prev["inventory"])  # wrong screen: close it
            return
        if station is None:
            a["inventory"] = int(not env.prev["inventory"])
            return
        cell = self._nearest_block(station)
        mob, looking_at = env._target()
        if looking_at == cell:
            a["use"] = int(not env.prev["use"])
            return
        self._go(a, cell[0] + 0.5, cell[1] + 0.5, 2.0)

    def _craft(self, a: dict, target: str) -> None:
        env = self.env
        chain = recipe_chain(target, env.player.inventory)
        if not chain:
            return
        screen = "table" if any(RECIPE_BY_OUTPUT[c].needs_table for c in chain) else "inventory"
        if env.gui is None or env.gui.screen != screen:
            self._open(a, "crafting_table" if screen == "table" else None)
            self.pause = int(self.rng.integers(2, 8)) if a["inventory"] or a["use"] else 0  # taking the screen in
            return
        index = [r.output for r in G.recipes_for(screen)].index(chain[0])
        self._click_at(a, G.button_rect(index))

    def _smelt(self, a: dict, target: str) -> None:
        env = self.env
        if env.gui is None or env.gui.screen != "furnace":
            self._open(a, "furnace")
            self.pause = int(self.rng.integers(2, 8)) if a["use"] else 0
            return
        furnace = env.furnaces[env.gui.furnace_cell]
        if furnace.output is not None:
            self._click_at(a, G.SLOTS["output"])
        elif furnace.input is None:
            self._click_at(a, G.SLOTS["input"])
        elif furnace.fuel is None and furnace.burn_left <= 0:
            self._click_at(a, G.SLOTS["fuel"])
        elif self.rng.random() < 0.2:  # wait, fidgeting with the cursor
            a["camera"] = np.array([self.rng.normal(0, 1), self.rng.normal(0, 1)])


def make_expert(env, seed: int | None = None) -> Expert:
    return Expert(env, seed)
