"""Blocks, items, drops, fuels and recipes of the embedded testbed (a small, fixed subset of Minecraft)."""

from __future__ import annotations

from dataclasses import dataclass

# block id -> (name, base RGB, hardness in attack steps without a tool, drop item, tool needed for the drop)
BLOCKS: dict[int, tuple[str, tuple[int, int, int], int, str, str | None]] = {
    1: ("oak_log", (109, 85, 50), 12, "oak_log", None),
    2: ("stone", (125, 125, 125), 30, "cobblestone", "pickaxe"),
    3: ("coal_ore", (110, 110, 110), 34, "coal", "pickaxe"),
    4: ("iron_ore", (135, 125, 115), 40, "iron_ore", "stone_pickaxe"),
    5: ("dirt", (134, 96, 67), 6, "dirt", None),
    6: ("sand", (219, 207, 163), 6, "sand", None),
    7: ("crafting_table", (150, 110, 60), 12, "crafting_table", None),
    8: ("furnace", (90, 90, 90), 30, "furnace", "pickaxe"),
    9: ("bedrock", (50, 50, 55), 10**9, "", None),
}
BLOCK_ID = {name: i for i, (name, *_rest) in BLOCKS.items()}
ORE_SPECKLE = {"coal_ore": (25, 25, 25), "iron_ore": (216, 175, 147)}

#: item colours for HUD icons and dropped-item sprites
ITEM_COLORS: dict[str, tuple[int, int, int]] = {
    "oak_log": (109, 85, 50), "oak_planks": (180, 144, 90), "stick": (130, 100, 60), "cobblestone": (110, 110, 110),
    "coal": (30, 30, 30), "charcoal": (60, 45, 35), "iron_ore": (216, 175, 147), "iron_ingot": (220, 220, 220),
    "dirt": (134, 96, 67), "sand": (219, 207, 163), "glass": (200, 230, 240), "crafting_table": (150, 110, 60),
    "furnace": (90, 90, 90), "wooden_pickaxe": (160, 120, 70), "stone_pickaxe": (140, 140, 140),
    "wooden_sword": (170, 130, 80), "beef": (200, 60, 60), "cooked_beef": (140, 70, 40), "porkchop": (240, 150, 150),
    "mutton": (190, 70, 70), "chicken": (240, 200, 180), "rotten_flesh": (120, 90, 60), "white_wool": (240, 240, 240),
    "feather": (250, 250, 250),
}
TOOL_TIER = {"wooden_pickaxe": 1, "stone_pickaxe": 2}
FUEL = {"coal": 8, "charcoal": 8, "oak_planks": 2, "oak_log": 2}        # items smelted per fuel item
SMELTS = {"iron_ore": "iron_ingot", "oak_log": "charcoal", "sand": "glass", "beef": "cooked_beef"}
SMELT_STEPS = 24                                                        # steps per smelted item


@dataclass(frozen=True)
class Recipe:
    output: str
    count: int
    inputs: tuple[tuple[str, int], ...]
    needs_table: bool


RECIPES: tuple[Recipe, ...] = (
    Recipe("oak_planks", 4, (("oak_log", 1),), False),
    Recipe("stick", 4, (("oak_planks", 2),), False),
    Recipe("crafting_table", 1, (("oak_planks", 4),), False),
    Recipe("wooden_pickaxe", 1, (("oak_planks", 3), ("stick", 2)), True),
    Recipe("stone_pickaxe", 1, (("cobblestone", 3), ("stick", 2)), True),
    Recipe("wooden_sword", 1, (("oak_planks", 2), ("stick", 1)), True),
    Recipe("furnace", 1, (("cobblestone", 8),), True),
)
RECIPE_BY_OUTPUT = {r.output: r for r in RECIPES}

# mob -> (health, speed cells/step, drop item, RGB, sprite width, sprite height, hostile)
MOBS: dict[str, tuple[int, float, str, tuple[int, int, int], float, float, bool]] = {
    "cow": (10, 0.03, "beef", (90, 60, 40), 0.9, 1.3, False),
    "pig": (10, 0.03, "porkchop", (240, 160, 170), 0.9, 0.9, False),
    "sheep": (8, 0.03, "white_wool", (230, 230, 230), 0.9, 1.2, False),
    "chicken": (4, 0.04, "feather", (250, 250, 245), 0.5, 0.7, False),
    "zombie": (20, 0.045, "rotten_flesh", (70, 130, 70), 0.6, 1.9, True),
}
