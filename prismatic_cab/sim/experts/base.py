"""The scripted expert's core: per-step dispatch on ``env.active``'s group, movement/cursor helpers.

The expert reads privileged env state. It walks and turns with bounded, jittery camera moves,
hesitates, steers the GUI cursor onto buttons and clicks, picks dropped items up when the next
subtask needs them, and keeps acting for a while after the last success so recordings hold
post-boundary behaviour. It follows ``env.active`` (set by the caller or a switcher). The group
skills live in ``world_skills`` (mine, combat) and ``gui_skills`` (craft, smelt); the optional
behaviour noise in ``noise``.

``view`` says whether the expert may act on what a player cannot see. ``privileged`` (the default, every
recording so far): it turns straight toward the nearest target wherever it is and swings at a mob only when
the (unseen) attack cooldown has run out. ``observable`` (issue 18's behaviour-cloning lever): its actions
follow from what the frames show -- a target outside the 70-degree field of view is searched for by turning
one way at a fixed rate, targets in view are preferred to nearer ones behind, and attack is held while a
mob is in the crosshair (the hit lands when the cooldown allows, as holding the button does in the game).
A policy imitating it from pixels is then not asked to know where an unseen cow is, nor a hidden counter.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.sim import gui as G
from prismatic_cab.sim.experts import gui_skills, world_skills
from prismatic_cab.sim.experts.noise import ExpertNoise, NoiseInjector, as_noise
from prismatic_cab.sim.items import BLOCK_ID
from prismatic_cab.sim.render import FOV
from prismatic_cab.sim.world import angle_to

MAX_TURN = 9.5     # degrees per step (inside the mu-law camera range)
MAX_CURSOR = 4.0   # degrees (x 6.7 px) per step when steering the GUI cursor
VIEWS = ("privileged", "observable")
IN_VIEW = FOV / 2 - 5.0   # degrees off the view axis within which a target counts as seen (5 of margin)
SEARCH_TURN = 8.0         # degrees per step of the observable expert's search turn (always the same way)


def idle() -> dict:
    a = {k: 0 for k in ENV_BUTTON_KEYS}
    a["camera"] = np.zeros(2)
    return a


class Expert:
    def __init__(self, env, seed: int | None = None, post_steps: tuple[int, int] = (30, 90),
                 noise: float | ExpertNoise = 0.0, view: str = "privileged") -> None:
        if view not in VIEWS:
            raise ValueError(f"view: expected one of {list(VIEWS)}, got {view!r}")
        self.env = env
        self.view = view
        self.steady = False   # motion jitter drawn but not applied (``intended_action(steady=True)``'s labels)
        seed = seed if seed is not None else env._seed + 7919
        self.rng = np.random.default_rng(seed)
        self.noise = NoiseInjector(as_noise(noise), seed)
        self.post_range = post_steps
        self.post_left: int | None = None
        self.pause = 0
        self.stuck, self.last_pos, self.unstick = 0, None, 0
        self.click_phase = 0
        self.retreating = False
        self.avoid: dict[tuple[int, int], int] = {}   # target cells behind a workstation -> until step
        self.done = False

    # --- helpers ---------------------------------------------------------------------------------
    def _turn(self, a: dict, want_yaw_delta: float, want_pitch: float = 10.0) -> None:
        p = self.env.player
        # steady: the jitter is drawn and dropped, so the rng stream (and every later choice) is the executed one's
        yaw = float(np.clip(want_yaw_delta + self._jitter(1.2), -MAX_TURN, MAX_TURN))
        pitch = float(np.clip((want_pitch - p.pitch) * 0.3 + self._jitter(0.6), -MAX_TURN, MAX_TURN))
        a["camera"] = np.array([pitch, yaw])

    def _gain(self) -> float:
        """The cursor's per-step share of the way to go: uniform in [0.3, 0.7], its mean 0.5 when ``steady``."""
        gain = self.rng.uniform(0.3, 0.7)
        return 0.5 if self.steady else gain

    def _jitter(self, sd: float) -> float:
        noise = self.rng.normal(0, sd)
        return 0.0 if self.steady else noise

    def in_view(self, tx: float, tz: float) -> bool:
        """Whether (tx, tz) lies within the field of view (by angle; what a player could see of it)."""
        p = self.env.player
        return abs(angle_to(p.x, p.z, p.yaw, tx, tz)) <= IN_VIEW

    def candidates(self, points, xz):
        """The targets to choose among (``xz(point)`` -> (x, z)): all of them, or with ``view="observable"`` those in
        view when any is."""
        if self.view != "observable":
            return points
        return [q for q in points if self.in_view(*xz(q))] or points

    def nearest(self, points, xz):
        """The nearest of ``candidates(points, xz)``."""
        p = self.env.player
        return min(self.candidates(points, xz), key=lambda q: math.hypot(xz(q)[0] - p.x, xz(q)[1] - p.z))

    def _go(self, a: dict, tx: float, tz: float, stop: float) -> bool:
        """Turn toward (tx, tz) and walk until within ``stop``; True once there and facing it. With
        ``view="observable"`` a target out of view is searched for: a fixed turn, no step."""
        p = self.env.player
        delta = angle_to(p.x, p.z, p.yaw, tx, tz)
        dist = math.hypot(tx - p.x, tz - p.z)
        if self.view == "observable" and abs(delta) > IN_VIEW:
            self._turn(a, SEARCH_TURN)
            return False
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

    def _nearest_block(self, name: str, exclude: set | frozenset = frozenset()):
        p, grid = self.env.player, self.env.grid
        cells = np.argwhere(grid == BLOCK_ID[name])
        if exclude:
            cells = np.array([c for c in cells if tuple(int(v) for v in c) not in exclude]).reshape(-1, 2)
        if not len(cells):
            return None
        cells = np.asarray(self.candidates(cells, lambda c: (c[0] + 0.5, c[1] + 0.5)))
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
        dx = float(np.clip((cx - x) * 0.15 * self._gain() + self._jitter(0.4), -MAX_CURSOR, MAX_CURSOR))
        dy = float(np.clip((cy - y) * 0.15 * self._gain() + self._jitter(0.4), -MAX_CURSOR, MAX_CURSOR))
        a["camera"] = np.array([dy, dx])
        return False

    # --- policy ----------------------------------------------------------------------------------
    def intended_action(self, steady: bool = False) -> dict:
        """The action this expert would send now with its noise off, leaving its own state untouched.

        Why: a noised expert's recording can be labelled with what the expert meant rather than what its noise sent
        (DART-style labels, ``record_noisy_episode(labels="intended")``); a copy computes it (the env shared, not
        copied; the skills only read it), so the executed episode stays the one the plain recording holds.
        ``steady`` also drops the motion jitter of its turns and cursor moves (N(0, 1.2) degrees of yaw every step,
        a random cursor gain): the camera it meant, a function of the state (``labels="steady"``).
        """
        shadow = copy.deepcopy(self, memo={id(self.env): self.env})
        shadow.noise = NoiseInjector(as_noise(0.0), 0)
        shadow.steady = steady
        return shadow()

    def __call__(self, obs=None, info=None) -> dict:
        override = self.noise.override(self.env)
        if override is not None:
            self.click_phase = 0
            return override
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
            world_skills.mine(self, a, task.target)
        elif task.group == "combat":
            world_skills.combat(self, a, task.target)
        elif task.group == "craft":
            gui_skills.craft(self, a, task.target)
        elif task.group == "smelt":
            gui_skills.smelt(self, a, task.target)
        else:
            raise ValueError(f"task.group: no expert skill for {task.group!r} ({task.task_id})")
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
