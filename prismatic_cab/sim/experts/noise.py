"""The experts' behaviour-noise knob: random actions and wandering spells, so banks can hold failures.

``ExpertNoise`` has three fields:

- ``random_action_prob``: per step, with this probability the expert's action is replaced by a
  random one (each of forward/back/left/right/jump/sneak/sprint/attack/use pressed with p=0.25,
  ``inventory`` with p=0.05, camera uniform in [-9.5, 9.5] degrees on both axes); the expert's
  own policy is not consulted on that step;
- ``wander_prob``: per step (when not already wandering), the probability that a wandering spell
  starts: for ``wander_steps`` steps (uniform in [lo, hi)) the expert forgets the task, closes any
  open screen and walks with a slowly drifting heading, never attacking or using;
- ``wander_steps``: (lo, hi) of the spell length.

``from_level(eps)`` is what ``make_expert(env, noise=eps)`` uses for a float eps in [0, 1]:
``ExpertNoise(random_action_prob=eps, wander_prob=eps / 50, wander_steps=(20, 60))``; at eps=0.5 a
600-step episode holds about 6 spells of ~40 steps. eps=0 draws no random number at all, so the
expert behaves exactly as without the knob. Noise draws come from their own generator, so the
expert's own jitter for a given seed does not depend on the noise level's draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS

MAX_TURN = 9.5
_RANDOM_KEYS = ("forward", "back", "left", "right", "jump", "sneak", "sprint", "attack", "use")


@dataclass(frozen=True)
class ExpertNoise:
    random_action_prob: float = 0.0
    wander_prob: float = 0.0
    wander_steps: tuple[int, int] = (20, 60)

    def __post_init__(self) -> None:
        for name in ("random_action_prob", "wander_prob"):
            value = getattr(self, name)
            if not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"ExpertNoise.{name}: {value!r} is not a probability in [0, 1]")
        lo, hi = self.wander_steps
        if not (1 <= int(lo) < int(hi)):
            raise ValueError(f"ExpertNoise.wander_steps: {self.wander_steps!r} must be (lo, hi) with 1 <= lo < hi")

    @classmethod
    def from_level(cls, noise: float) -> ExpertNoise:
        if not 0.0 <= float(noise) <= 1.0:
            raise ValueError(f"noise: {noise!r} is not a level in [0, 1] (or pass an ExpertNoise)")
        return cls(random_action_prob=float(noise), wander_prob=float(noise) / 50, wander_steps=(20, 60))

    @property
    def off(self) -> bool:
        return self.random_action_prob == 0.0 and self.wander_prob == 0.0


def as_noise(noise: float | ExpertNoise) -> ExpertNoise:
    if isinstance(noise, ExpertNoise):
        return noise
    if isinstance(noise, (int, float, np.floating, np.integer)) and not isinstance(noise, bool):
        return ExpertNoise.from_level(float(noise))
    raise TypeError(f"noise: expected a float in [0, 1] or an ExpertNoise, got {type(noise).__name__}")


class NoiseInjector:
    """Decides per step whether the expert acts, a random action is sent, or a wandering spell goes on."""

    def __init__(self, noise: ExpertNoise, seed: int) -> None:
        self.noise = noise
        self.rng = np.random.default_rng([seed, 0x5EED])
        self.wander_left = 0
        self.drift = 0.0
        self.random_actions = self.wander_spells = 0   # counters, for tests and reports
        self.acted = False                             # whether the last ``override`` replaced the expert's action

    def override(self, env) -> dict | None:
        """The action to send instead of the expert's, or None to let the expert act."""
        action = self._override(env)
        self.acted = action is not None
        return action

    def _override(self, env) -> dict | None:
        if self.noise.off:
            return None
        if self.wander_left > 0:
            self.wander_left -= 1
            return self._wander(env)
        if self.rng.random() < self.noise.wander_prob:
            lo, hi = self.noise.wander_steps
            self.wander_left = int(self.rng.integers(lo, hi)) - 1
            self.drift = float(self.rng.normal(0, 3))
            self.wander_spells += 1
            return self._wander(env)
        if self.rng.random() < self.noise.random_action_prob:
            self.random_actions += 1
            return self._random()
        return None

    def _random(self) -> dict:
        a = {k: 0 for k in ENV_BUTTON_KEYS}
        for k in _RANDOM_KEYS:
            a[k] = int(self.rng.random() < 0.25)
        a["inventory"] = int(self.rng.random() < 0.05)
        a["camera"] = self.rng.uniform(-MAX_TURN, MAX_TURN, 2)
        return a

    def _wander(self, env) -> dict:
        a = {k: 0 for k in ENV_BUTTON_KEYS}
        a["camera"] = np.zeros(2)
        if env.gui is not None:
            a["inventory"] = int(not env.prev["inventory"])  # close the screen, then walk off
            return a
        self.drift = float(np.clip(self.drift + self.rng.normal(0, 0.8), -MAX_TURN, MAX_TURN))
        a["camera"] = np.array([float(self.rng.normal(0, 0.5)) - 0.05 * env.player.pitch, self.drift])
        a["forward"] = int(self.rng.random() < 0.85)
        a["jump"] = int(self.rng.random() < 0.03)
        return a
