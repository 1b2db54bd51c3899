"""Scripted, noisy, human-like experts for every testbed task and composite (see ``base``).

``make_expert(env, seed=None, noise=0.0, view="privileged")`` is the public entry point; ``noise`` is a level
in [0, 1] or an ``ExpertNoise`` (documented in ``noise``); ``view`` in ``base``.
"""

from __future__ import annotations

from prismatic_cab.sim.experts.base import Expert, idle
from prismatic_cab.sim.experts.gui_skills import recipe_chain
from prismatic_cab.sim.experts.noise import ExpertNoise


def make_expert(env, seed: int | None = None, noise: float | ExpertNoise = 0.0,
                view: str = "privileged") -> Expert:
    """An expert for ``env``'s task(s); ``seed`` defaults to one derived from the env's seed; ``view``: whether it
    acts on what a player cannot see (``base`` docstring)."""
    return Expert(env, seed, noise=noise, view=view)


__all__ = ["Expert", "ExpertNoise", "idle", "make_expert", "recipe_chain"]
