"""An embedded Minecraft-like testbed with MineStudio's interfaces (see ``env`` for what it models)."""

from prismatic_cab.sim.env import MinecraftLikeEnv, make_env
from prismatic_cab.sim.tasks import COMPOSITES, SINGLE_TASKS, SUBTASKS, TASKS

__all__ = ["MinecraftLikeEnv", "make_env", "TASKS", "SINGLE_TASKS", "SUBTASKS", "COMPOSITES"]

from prismatic_cab.sim.experts import ExpertNoise, make_expert  # noqa: E402

__all__ += ["ExpertNoise", "make_expert"]
