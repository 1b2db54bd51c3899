"""``MinecraftLikeEnv``: a small, fast, deterministic gymnasium environment with MineStudio's interfaces.

Actions are MineStudio "env" dicts (20 binary keys + ``camera`` [pitch, yaw] degrees); observations
``{"image": HxWx3 uint8}``; ``info`` holds cumulative stats as nested dicts
(``info["mine_block"]["oak_log"]``, ``craft_item``, ``kill_entity``, ``pickup``, ``use_item``),
``inventory``, ``isGuiOpen``, ``health`` and, for the recorder, the cursor and player pose.

The paper's phenomena exist by construction:
- *anticipatory* evidence: mining shows the target block cracking over many steps before the
  ``mine_block`` event; a mob flashes red and is knocked back before it dies; a creeper flashes
  and swells while its fuse burns;
- *confirmatory* evidence: crafting and smelting change only the GUI/HUD (the inventory and
  hotbar counts) at the event, and a mined block pops an item that is picked up afterwards;
- *target out of view*: mobs wander and spawn anywhere, including behind the player.
Hostile mobs hurt the player (zombie/spider melee, skeleton arrows, creeper explosions; see
``mobs``); the right pickaxe tier is needed for an ore's drop and ``mine_block`` stat (``items``).
Per-task cues are tabulated in ``tasks``. Death does not end an episode: the inventory drops
where the player died and the player respawns at the spawn point. Composite episodes track every
subtask's first-success step, whatever the active one (which the caller sets). Same seed + same
actions -> identical frames and infos.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.sim import gui as G
from prismatic_cab.sim.items import BLOCKS, PICKAXE_SPEED, TOOL_TIER, WEAPON_DAMAGE
from prismatic_cab.sim.mobs import step_arrows, step_mob
from prismatic_cab.sim.render import Renderer
from prismatic_cab.sim.tasks import resolve
from prismatic_cab.sim.world import REACH, DroppedItem, angle_to, cast, free, generate

STAT_TYPES = ("mine_block", "craft_item", "kill_entity", "pickup", "use_item")
COUNTS_PER_DEGREE = 1 / 0.15


class MinecraftLikeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task: str | list[str], seed: int = 0, render_size: tuple[int, int] = (640, 360),
                 max_steps: int | None = None, draw_cursor: bool = True) -> None:
        self.subtasks, self.spec = resolve(task)
        self.task_ids = [s.task_id for s in self.subtasks]
        self.instructions = [s.task.instructions for s in self.subtasks]
        self.max_steps = max_steps or (600 if len(self.subtasks) == 1 else 1800)
        self.renderer = Renderer(*render_size)
        self.draw_cursor = draw_cursor
        self._seed = seed
        self.observation_space = gym.spaces.Dict({"image": gym.spaces.Box(0, 255, (render_size[1], render_size[0], 3),
                                                                          np.uint8)})
        self.action_space = gym.spaces.Dict({**{k: gym.spaces.Discrete(2) for k in ENV_BUTTON_KEYS},
                                             "camera": gym.spaces.Box(-180.0, 180.0, (2,), np.float32)})

    # --- gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        self._seed = self._seed if seed is None else seed
        self.rng = np.random.default_rng(self._seed)
        self.grid, self.player, self.mobs, self.spawn = generate(self.spec, self.rng)
        self.items: list[DroppedItem] = []
        self.arrows = []
        self.explosions = self.arrow_hits = 0
        self.stats = {k: {} for k in STAT_TYPES}
        self.gui: G.GuiState | None = None
        self.furnaces: dict[tuple[int, int], G.FurnaceState] = {}
        self.t = 0
        self.mining = (None, 0)       # (cell, progress)
        self.attack_cooldown = 0
        self.prev = {k: 0 for k in ENV_BUTTON_KEYS}
        self.active = 0
        self.success_t: list[int | None] = [None] * len(self.subtasks)
        self.deaths = 0
        self._start = self._success_counts()
        return self._obs(), self._info()

    def set_active(self, index: int) -> None:
        """Which sub-instruction is active (the switching wrapper's decision)."""
        self.active = int(np.clip(index, 0, len(self.subtasks) - 1))

    @property
    def instruction(self) -> str:
        return self.instructions[self.active][0]

    def step(self, action: dict):
        keys = {k: _pressed(action.get(k, 0)) for k in ENV_BUTTON_KEYS}
        camera = action.get("camera")
        pitch, yaw = (0.0, 0.0) if camera is None else (float(camera[0]), float(camera[1]))
        pressed = {k: keys[k] and not self.prev[k] for k in keys}
        for i in range(1, 10):
            if keys[f"hotbar.{i}"]:
                self.player.hotbar = i - 1
        if pressed["inventory"]:
            self.gui = None if self.gui is not None else G.GuiState("inventory")
        elif self.gui is not None:
            self._gui_step(pitch, yaw, pressed)
        else:
            self._world_step(keys, pressed, pitch, yaw)
        self._tick_world()
        self.prev = keys
        self.t += 1
        self._track_success()
        terminated = False
        truncated = self.t >= self.max_steps
        return self._obs(), 0.0, terminated, truncated, self._info()

    # --- player actions --------------------------------------------------------------------------
    def _gui_step(self, pitch: float, yaw: float, pressed: dict) -> None:
        cur = self.gui.cursor
        cur[0] = float(np.clip(cur[0] + yaw * COUNTS_PER_DEGREE, 0, G.SCREEN[0] - 1))
        cur[1] = float(np.clip(cur[1] + pitch * COUNTS_PER_DEGREE, 0, G.SCREEN[1] - 1))
        if pressed["attack"]:
            furnace = self.furnaces.get(self.gui.furnace_cell) if self.gui.furnace_cell else None
            G.click(self.gui, self.player.inventory, furnace, self.stats)

    def _world_step(self, keys: dict, pressed: dict, pitch: float, yaw: float) -> None:
        p = self.player
        p.yaw = (p.yaw + yaw) % 360.0
        p.pitch = float(np.clip(p.pitch + pitch, -60.0, 60.0))
        speed = 0.18 if keys["sprint"] else 0.05 if keys["sneak"] else 0.12
        fwd = keys["forward"] - keys["back"]
        side = keys["right"] - keys["left"]
        if fwd or side:
            rad = math.radians(p.yaw)
            dx = (fwd * math.cos(rad) - side * math.sin(rad)) * speed
            dz = (fwd * math.sin(rad) + side * math.cos(rad)) * speed
            self._move(dx, dz)
        if pressed["jump"] and p.jump == 0:
            p.jump = 8
        target_mob, target_cell = self._target()
        if keys["attack"]:
            if target_mob is not None:
                self.mining = (None, 0)
                if self.attack_cooldown == 0:
                    self._hit(target_mob)
            elif target_cell is not None:
                self._mine(target_cell)
        else:
            self.mining = (None, 0)
        if pressed["use"] and target_cell is not None and self.grid[target_cell]:  # not just broken by attack
            name = BLOCKS[int(self.grid[target_cell])].name
            if name == "crafting_table":
                self.gui = G.GuiState("table")
            elif name == "furnace":
                self.furnaces.setdefault(target_cell, G.FurnaceState())
                self.gui = G.GuiState("furnace", furnace_cell=target_cell)

    def _move(self, dx: float, dz: float) -> None:
        p = self.player
        if free(self.grid, p.x + dx, p.z):
            p.x += dx
        if free(self.grid, p.x, p.z + dz):
            p.z += dz

    def _target(self):
        """(mob in the crosshair, block in the crosshair), each within reach; the nearer one wins."""
        p = self.player
        hit = cast(self.grid, p.x, p.z, p.yaw, REACH)
        block_dist = hit[1] if hit else REACH
        best, best_d = None, block_dist
        for mob in self.mobs:
            d = math.hypot(mob.x - p.x, mob.z - p.z)
            if d < best_d:
                off = abs(math.radians(self._angle_to(mob.x, mob.z)))
                if off < math.atan2(mob.spec.width / 2 + 0.15, max(d, 0.3)):
                    best, best_d = mob, d
        if best is not None:
            return best, None
        return None, hit[0] if hit else None

    def _angle_to(self, x: float, z: float) -> float:
        return angle_to(self.player.x, self.player.z, self.player.yaw, x, z)

    def _tool_tier(self) -> int:
        return max((TOOL_TIER[i] for i in self.player.inventory if i in TOOL_TIER), default=0)

    def _weapon_damage(self) -> int:
        return max((WEAPON_DAMAGE[i] for i in self.player.inventory if i in WEAPON_DAMAGE), default=1)

    def _mine(self, cell: tuple[int, int]) -> None:
        block = BLOCKS[int(self.grid[cell])]
        if block.name == "bedrock":
            return
        tier = self._tool_tier()
        rate = PICKAXE_SPEED[tier] if tier >= 1 and block.tier >= 1 else 1.0
        progress = (self.mining[1] if self.mining[0] == cell else 0) + rate
        if progress < block.hardness:
            self.mining = (cell, progress)
            return
        self.grid[cell] = 0
        self.mining = (None, 0)
        if tier >= block.tier:  # harvested: drop + stat; a weaker tool only breaks it
            self.stats["mine_block"][block.name] = self.stats["mine_block"].get(block.name, 0) + 1
            self.items.append(DroppedItem(block.drop, 1, cell[0] + 0.5, cell[1] + 0.5))

    def _hit(self, mob) -> None:
        damage = self._weapon_damage()
        mob.health -= damage
        mob.hurt = 6
        self.attack_cooldown = 6
        away = math.atan2(mob.z - self.player.z, mob.x - self.player.x)
        self._push(mob, 0.35 * math.cos(away), 0.35 * math.sin(away))
        mob.heading = math.degrees(away) + self.rng.uniform(-40, 40)
        if mob.health <= 0:
            self.mobs.remove(mob)
            self.stats["kill_entity"][mob.kind] = self.stats["kill_entity"].get(mob.kind, 0) + 1
            for k, drop in enumerate(mob.spec.drops):
                self.items.append(DroppedItem(drop, 1, mob.x + 0.15 * k, mob.z))

    def _push(self, mob, dx: float, dz: float) -> None:
        if free(self.grid, mob.x + dx, mob.z, 0.3):
            mob.x += dx
        if free(self.grid, mob.x, mob.z + dz, 0.3):
            mob.z += dz

    # --- world dynamics --------------------------------------------------------------------------
    def _tick_world(self) -> None:
        p = self.player
        p.jump = max(0, p.jump - 1)
        self.attack_cooldown = max(0, self.attack_cooldown - 1)
        for mob in list(self.mobs):
            step_mob(self, mob)
        step_arrows(self)
        for item in list(self.items):
            item.age += 1
            if item.age > 6 and math.hypot(item.x - p.x, item.z - p.z) < 1.4:
                self.items.remove(item)
                p.inventory[item.item] = p.inventory.get(item.item, 0) + item.count
                self.stats["pickup"][item.item] = self.stats["pickup"].get(item.item, 0) + item.count
        for furnace in self.furnaces.values():
            furnace.tick()
        if self.t % 80 == 79 and p.health < 20:
            p.health += 1
        if p.health <= 0:
            self._die()

    def _die(self) -> None:
        p = self.player
        for item, n in p.inventory.items():
            jitter = self.rng.uniform(-0.5, 0.5, 2)
            self.items.append(DroppedItem(item, n, p.x + jitter[0], p.z + jitter[1]))
        p.inventory = {}
        p.x, p.z = self.spawn
        p.health, p.pitch = 20, 0.0
        self.gui, self.mining = None, (None, 0)
        self.deaths += 1

    # --- bookkeeping -----------------------------------------------------------------------------
    def _success_counts(self) -> list[int]:
        return [self.stats[s.task.stat_type].get(s.task.stat_item, 0) for s in self.subtasks]

    def _track_success(self) -> None:
        for i, (now, start) in enumerate(zip(self._success_counts(), self._start)):
            if self.success_t[i] is None and now > start:
                self.success_t[i] = self.t - 1  # the step whose action caused it (0-based)

    def _obs(self) -> dict:
        return {"image": self.render_frame(cursor=self.draw_cursor)}

    def render_frame(self, cursor: bool = True) -> np.ndarray:
        return self.renderer.render(self, cursor=cursor)

    def render(self):
        return self.render_frame()

    def _info(self) -> dict:
        p = self.player
        info = {k: dict(v) for k, v in self.stats.items()}
        info.update({
            "inventory": dict(p.inventory), "isGuiOpen": self.gui is not None, "health": p.health,
            "cursor": tuple(self.gui.cursor) if self.gui else (640.0, 360.0), "player_pos": (p.x, 1.0, p.z),
            "yaw": p.yaw, "pitch": p.pitch, "hotbar": p.hotbar, "active_task": self.task_ids[self.active],
            "subtask_success": list(self.success_t), "deaths": self.deaths, "t": self.t,
            "explosions": self.explosions, "arrow_hits": self.arrow_hits,
        })
        info["subtask_success"] = list(self.success_t)
        return info


def _pressed(value) -> int:
    if isinstance(value, (bool, int, np.integer)):
        return int(value != 0)
    return int(np.any(value))


def make_env(task: str | list[str], seed: int = 0, render_size: tuple[int, int] = (640, 360),
             **kwargs) -> MinecraftLikeEnv:
    env = MinecraftLikeEnv(task, seed=seed, render_size=render_size, **kwargs)
    env.reset(seed=seed)
    return env
