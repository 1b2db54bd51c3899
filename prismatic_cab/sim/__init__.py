"""An embedded Minecraft-like testbed with MineStudio's interfaces (see ``env`` for what it models)."""

from prismatic_cab.sim.env import MinecraftLikeEnv, make_env
from prismatic_cab.sim.tasks import COMPOSITES, TASKS

__all__ = ["MinecraftLikeEnv", "make_env", "TASKS", "COMPOSITES"]

from prismatic_cab.sim.experts import make_expert  # noqa: E402

__all__ += ["make_expert"]
