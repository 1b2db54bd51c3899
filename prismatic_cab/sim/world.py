"""The arena: a seeded 2.5-D block grid (every solid block is a full-height column), the player and mobs.

Coordinates are in blocks on the (x, z) ground plane; yaw 0 looks along +x and grows to the right;
pitch > 0 looks down, as in Minecraft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from prismatic_cab.sim.items import BLOCK_ID, MOBS
from prismatic_cab.sim.tasks import SimTask

SIZE = 26                 # arena edge incl. the bedrock border
REACH = 4.0               # interaction distance in blocks
EYE_HEIGHT = 0.62         # of a 1-block-high column


@dataclass
class Mob:
    kind: str
    x: float
    z: float
    heading: float
    health: int
    hurt: int = 0          # steps of red flash left
    turn_in: int = 0       # steps until the next wander decision
    attack_cooldown: int = 0
    uid: int = 0
    fuse: int = 0          # creeper: steps of fuse burnt (see ``mobs``)
    strafe: int = 1        # skeleton: strafing direction (+1 right, -1 left)

    @property
    def spec(self):
        return MOBS[self.kind]


@dataclass
class DroppedItem:
    item: str
    count: int
    x: float
    z: float
    age: int = 0           # drives the pop-and-bob animation


@dataclass
class Player:
    x: float
    z: float
    yaw: float
    pitch: float = 0.0
    health: int = 20
    jump: int = 0
    inventory: dict[str, int] = field(default_factory=dict)
    hotbar: int = 0


def generate(spec: SimTask, rng: np.random.Generator) -> tuple[np.ndarray, Player, list[Mob], tuple[float, float]]:
    grid = np.zeros((SIZE, SIZE), dtype=np.uint8)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = BLOCK_ID["bedrock"]
    spawn = (SIZE / 2 + rng.uniform(-1, 1), SIZE / 2 + rng.uniform(-1, 1))
    free = [(i, j) for i in range(2, SIZE - 2) for j in range(2, SIZE - 2)
            if math.hypot(i + 0.5 - spawn[0], j + 0.5 - spawn[1]) > 2.2]
    rng.shuffle(free)
    wanted = dict(spec.blocks)
    for name in ("oak_log", "stone", "dirt", "sand", "coal_ore", "iron_ore"):  # scenery, randomised
        wanted[name] = max(wanted.get(name, 0), int(rng.integers(1, 4)))
    k = 0
    for name, count in wanted.items():
        for _ in range(count):
            i, j = free[k]
            k += 1
            grid[i, j] = BLOCK_ID[name]
    yaw = float(rng.uniform(0, 360))
    for n, station in enumerate(spec.stations):  # within reach, not necessarily in view
        angle = math.radians(yaw + rng.uniform(-150, 150) + 60 * n)
        i, j = int(spawn[0] + 2.6 * math.cos(angle)), int(spawn[1] + 2.6 * math.sin(angle))
        grid[i, j] = BLOCK_ID[station]
    mobs, uid = [], 0
    for kind, count in spec.mobs.items():
        for _ in range(count):
            i, j = free[k]
            k += 1
            while grid[i, j]:
                i, j = free[k]
                k += 1
            uid += 1
            mobs.append(Mob(kind, i + 0.5, j + 0.5, float(rng.uniform(0, 360)), MOBS[kind].health, uid=uid))
    player = Player(spawn[0], spawn[1], yaw, pitch=float(rng.uniform(-10, 15)), inventory=dict(spec.inventory))
    return grid, player, mobs, spawn


def solid(grid: np.ndarray, x: float, z: float) -> bool:
    i, j = int(math.floor(x)), int(math.floor(z))
    return not (0 <= i < grid.shape[0] and 0 <= j < grid.shape[1]) or grid[i, j] != 0


def free(grid: np.ndarray, x: float, z: float, radius: float = 0.25) -> bool:
    """A body of half-width ``radius`` centred at (x, z) overlaps no solid block."""
    return not any(solid(grid, x + ox, z + oz) for ox in (-radius, radius) for oz in (-radius, radius))


def cast(grid: np.ndarray, x: float, z: float, yaw: float,
         max_dist: float = REACH) -> tuple[tuple[int, int], float] | None:
    """First solid cell along the view direction within ``max_dist`` (DDA), with its distance."""
    dx, dz = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    i, j = int(math.floor(x)), int(math.floor(z))
    step_i, step_j = (1 if dx > 0 else -1), (1 if dz > 0 else -1)
    inv_x, inv_z = (abs(1 / dx) if dx else 1e30), (abs(1 / dz) if dz else 1e30)
    side_x = ((i + 1 - x) if dx > 0 else (x - i)) * inv_x
    side_z = ((j + 1 - z) if dz > 0 else (z - j)) * inv_z
    while True:
        if side_x < side_z:
            dist, side_x, i = side_x, side_x + inv_x, i + step_i
        else:
            dist, side_z, j = side_z, side_z + inv_z, j + step_j
        if dist > max_dist:
            return None
        if grid[i, j]:
            return (i, j), dist


def angle_to(px: float, pz: float, yaw: float, tx: float, tz: float) -> float:
    """Signed yaw change (degrees, in (-180, 180]) that faces (tx, tz) from (px, pz)."""
    want = math.degrees(math.atan2(tz - pz, tx - px))
    return (want - yaw + 180.0) % 360.0 - 180.0
