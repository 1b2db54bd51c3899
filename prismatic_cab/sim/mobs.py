"""Mob behaviours, one per ``MobSpec.behaviour``, and the skeleton's arrows.

- ``passive`` (cow, pig, sheep, chicken): wander, idle, flee faster while hurt;
- ``melee`` (zombie, spider): chase the player within 10 blocks and hit at arm's length;
- ``ranged`` (skeleton): keep a distance of 4-7 blocks, strafe, and shoot arrows (real projectiles
  that fly, stop at blocks and damage the player they reach) when it sees the player;
- ``explode`` (creeper): chase the player; within 2.5 blocks its fuse burns (it flashes white and
  swells -- the anticipatory cue), backing off lets the fuse cool down, and a full fuse explodes:
  damage falling off with distance, nearby blocks destroyed, the creeper gone (no kill stat).

Each function takes the env (grid, player, rng, mobs, arrows) and mutates it; the order of random
draws is part of the determinism contract (same seed + actions -> same episode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from prismatic_cab.sim.world import cast, free

FUSE_STEPS = 30            # creeper fuse length (1.5 s at 20 Hz, as in Minecraft)
FUSE_RANGE = 2.5           # the fuse burns while the player is this close
BLAST_RADIUS = 4.0         # explosion damage reaches 0 at this distance
BLOCK_BLAST_RADIUS = 1.6   # blocks destroyed around the creeper
ARROW_SPEED = 0.5          # cells per step
ARROW_LIFE = 40


@dataclass
class Arrow:
    x: float
    z: float
    dx: float
    dz: float
    damage: int
    age: int = 0


def step_mob(env, mob) -> None:
    mob.hurt = max(0, mob.hurt - 1)
    mob.attack_cooldown = max(0, mob.attack_cooldown - 1)
    behaviour = mob.spec.behaviour
    if behaviour in ("passive", "melee"):
        _passive_or_melee(env, mob)
    elif behaviour == "ranged":
        _ranged(env, mob)
    elif behaviour == "explode":
        _explode(env, mob)
    else:
        raise ValueError(f"MobSpec.behaviour: unknown {behaviour!r} for {mob.kind!r}; "
                         "expected passive | melee | ranged | explode")


def _dist(env, mob) -> float:
    return math.hypot(env.player.x - mob.x, env.player.z - mob.z)


def _face_player(env, mob) -> None:
    mob.heading = math.degrees(math.atan2(env.player.z - mob.z, env.player.x - mob.x))


def _wander_turn(env, mob) -> None:
    if mob.turn_in <= 0:
        mob.heading += float(env.rng.uniform(-120, 120))
        mob.turn_in = int(env.rng.integers(20, 60))


def _walk(env, mob, speed: float) -> None:
    rad = math.radians(mob.heading)
    nx, nz = mob.x + speed * math.cos(rad), mob.z + speed * math.sin(rad)
    if not free(env.grid, nx, nz, 0.3) or math.hypot(nx - env.player.x, nz - env.player.z) < 0.5:
        mob.turn_in = 0
    else:
        mob.x, mob.z = nx, nz


def _passive_or_melee(env, mob) -> None:
    p, spec = env.player, mob.spec
    dist = _dist(env, mob)
    hostile = spec.behaviour == "melee"
    if hostile and dist < 10:
        _face_player(env, mob)
        if dist < 1.1 and mob.attack_cooldown == 0:
            p.health -= spec.damage
            mob.attack_cooldown = 20
    else:
        _wander_turn(env, mob)
    mob.turn_in -= 1
    idle = not hostile and env.rng.random() < 0.3
    speed = 0.0 if idle or (hostile and dist < 0.9) else spec.speed * (2.0 if mob.hurt else 1.0)
    _walk(env, mob, speed)


def sees_player(env, mob, max_dist: float) -> bool:
    dist = _dist(env, mob)
    if dist >= max_dist:
        return False
    yaw = math.degrees(math.atan2(env.player.z - mob.z, env.player.x - mob.x))
    return cast(env.grid, mob.x, mob.z, yaw, dist) is None


def _ranged(env, mob) -> None:
    spec = mob.spec
    dist = _dist(env, mob)
    if sees_player(env, mob, 14.0):
        _face_player(env, mob)
        if mob.attack_cooldown == 0 and dist < 12:
            aim = math.radians(mob.heading + float(env.rng.normal(0, 3)))
            env.arrows.append(Arrow(mob.x + 0.4 * math.cos(aim), mob.z + 0.4 * math.sin(aim),
                                    ARROW_SPEED * math.cos(aim), ARROW_SPEED * math.sin(aim), spec.damage))
            mob.attack_cooldown = 35 + int(env.rng.integers(0, 15))
        if mob.turn_in <= 0:  # strafe direction for the next while
            mob.turn_in = int(env.rng.integers(15, 40))
            mob.strafe = 1 if env.rng.random() < 0.5 else -1
        mob.turn_in -= 1
        if dist > 7:
            _walk(env, mob, spec.speed)
        elif dist < 4:
            mob.heading += 180.0  # back away, slower than the player walks
            _walk(env, mob, spec.speed * (2.0 if mob.hurt else 1.0))
        else:
            mob.heading += 90.0 * mob.strafe
            _walk(env, mob, spec.speed * 0.6)
        return
    _wander_turn(env, mob)
    mob.turn_in -= 1
    _walk(env, mob, spec.speed)


def _explode(env, mob) -> None:
    spec = mob.spec
    dist = _dist(env, mob)
    if dist < FUSE_RANGE:
        mob.fuse += 1
    elif mob.fuse > 0:
        mob.fuse -= 1
    if mob.fuse >= FUSE_STEPS:
        detonate(env, mob)
        return
    if dist < 12:
        _face_player(env, mob)
        mob.turn_in -= 1
        _walk(env, mob, 0.0 if dist < 1.0 or mob.fuse > 0 else spec.speed * (2.0 if mob.hurt else 1.0))
        return
    _wander_turn(env, mob)
    mob.turn_in -= 1
    _walk(env, mob, spec.speed)


def detonate(env, mob) -> None:
    """The creeper explodes: damage by distance, blocks around it destroyed (no drops), creeper removed."""
    dist = _dist(env, mob)
    env.player.health -= int(round(mob.spec.damage * max(0.0, 1.0 - dist / BLAST_RADIUS)))
    r = int(math.ceil(BLOCK_BLAST_RADIUS))
    ci, cj = int(math.floor(mob.x)), int(math.floor(mob.z))
    bedrock = env.grid[0, 0]
    for i in range(max(1, ci - r), min(env.grid.shape[0] - 1, ci + r + 1)):
        for j in range(max(1, cj - r), min(env.grid.shape[1] - 1, cj + r + 1)):
            if env.grid[i, j] != bedrock and math.hypot(i + 0.5 - mob.x, j + 0.5 - mob.z) <= BLOCK_BLAST_RADIUS:
                env.grid[i, j] = 0
    if env.mining[0] is not None and env.grid[env.mining[0]] == 0:
        env.mining = (None, 0)
    env.mobs.remove(mob)
    env.explosions += 1


def step_arrows(env) -> None:
    """Move every arrow in two half-steps; it stops at a block or the player (damaging them) or when spent."""
    p = env.player
    for arrow in list(env.arrows):
        arrow.age += 1
        gone = arrow.age > ARROW_LIFE
        for _ in range(2):
            if gone:
                break
            arrow.x += arrow.dx / 2
            arrow.z += arrow.dz / 2
            if math.hypot(arrow.x - p.x, arrow.z - p.z) < 0.4:
                p.health -= arrow.damage
                env.arrow_hits += 1
                gone = True
            elif not free(env.grid, arrow.x, arrow.z, 0.0):
                gone = True
        if gone:
            env.arrows.remove(arrow)
