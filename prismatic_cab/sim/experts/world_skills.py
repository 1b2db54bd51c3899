"""Expert skills in the world: mining a block type and fighting a mob kind (incl. hostile tactics).

Mining digs through whatever stands in the way, except workstations (it picks another target block
behind which no workstation stands). Combat walks up and hits when the mob is in the crosshair;
against a creeper it backs off while the fuse burns (the white flash a player sees) and comes back
when it has cooled down; skeletons are simply chased (they back away slower than the player walks).
"""

from __future__ import annotations

import math

from prismatic_cab.sim.items import BLOCKS
from prismatic_cab.sim.world import angle_to

STATIONS = ("crafting_table", "furnace")

CREEPER_RETREAT_FUSE = 12   # back off once the fuse has burnt this long ...
CREEPER_RETURN_FUSE = 2     # ... and come back once it has cooled down to this


def mine(ex, a: dict, target: str) -> None:
    env = ex.env
    avoid = {c for c, until in ex.avoid.items() if until > env.t}
    cell = ex._nearest_block(target, exclude=avoid) or ex._nearest_block(target)
    if cell is None:
        return
    mob, looking_at = env._target()
    if looking_at is not None and mob is None and math.hypot(looking_at[0] + 0.5 - env.player.x,
                                                             looking_at[1] + 0.5 - env.player.z) < 3.2:
        in_way = BLOCKS[int(env.grid[looking_at])].name
        if looking_at != cell and in_way in STATIONS:  # never break a workstation
            if math.hypot(cell[0] + 0.5 - env.player.x, cell[1] + 0.5 - env.player.z) < 2.6:
                ex.avoid[cell] = env.t + 200  # it stands between us and the target: go for another block
            ex._go(a, cell[0] + 0.5, cell[1] + 0.5, 2.2)
            return
        if looking_at == cell or ex.rng.random() < 0.97:  # dig through what is in the way, too
            ex._turn(a, ex.rng.normal(0, 0.4))
            a["attack"] = 1
            return
    ex._go(a, cell[0] + 0.5, cell[1] + 0.5, 2.2)


def combat(ex, a: dict, target: str) -> None:
    env = ex.env
    mobs = [m for m in env.mobs if m.kind == target]
    if not mobs:
        return
    p = env.player
    mob = ex.nearest(mobs, lambda m: (m.x, m.z))
    if mob.spec.behaviour == "explode" and _creeper_retreat(ex, a, mob):
        return
    facing = ex._go(a, mob.x, mob.z, 1.6)
    hit_mob, block = env._target()
    dist = math.hypot(mob.x - p.x, mob.z - p.z)
    if hit_mob is mob or (facing and dist < 3.0 and block is None):
        if ex.view == "observable":   # held: the hit lands once the unseen cooldown allows
            a["attack"] = 1
        else:
            a["attack"] = int(env.attack_cooldown == 0 and ex.rng.random() < 0.8)
    elif block is not None and dist < 3.5 and abs(angle_to(p.x, p.z, p.yaw, mob.x, mob.z)) < 15:
        if BLOCKS[int(env.grid[block])].name in STATIONS:
            ex.unstick = max(ex.unstick, 16)  # never break a workstation: step around it
        else:
            a["attack"] = 1  # a block between us: dig through it
            a["forward"] = 0


def _creeper_retreat(ex, a: dict, mob) -> bool:
    """Walk backwards, still facing and hitting it, while its fuse burns; True while retreating."""
    if mob.fuse >= CREEPER_RETREAT_FUSE:
        ex.retreating = True
    elif mob.fuse <= CREEPER_RETURN_FUSE:
        ex.retreating = False
    if not ex.retreating:
        return False
    env, p = ex.env, ex.env.player
    ex._turn(a, angle_to(p.x, p.z, p.yaw, mob.x, mob.z))
    a["back"] = 1
    a["left" if (env.t // 20) % 2 else "right"] = int(ex.stuck > 2)  # slide along a wall behind us
    pos = (round(p.x, 2), round(p.z, 2))
    ex.stuck = ex.stuck + 1 if pos == ex.last_pos else 0
    ex.last_pos = pos
    hit_mob, _ = env._target()
    a["attack"] = int(hit_mob is mob and (ex.view == "observable" or env.attack_cooldown == 0))
    return True
