"""Blocks, items, tool tiers, weapons, fuels and recipes of the embedded testbed (a small, fixed subset of Minecraft).

Tool tiers follow Minecraft 1.16 (MineStudio's version): a block that needs a pickaxe of tier k
still breaks under a weaker tool (slowly by hand), but drops nothing *and* does not count in the
``mine_block`` stat -- the server only credits a harvested block. So the right pickaxe is a
task-critical initial condition of every ore task.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Block:
    name: str
    rgb: tuple[int, int, int]
    hardness: int          # attack steps to break by hand (pickaxes mine pickaxe blocks faster: PICKAXE_SPEED)
    drop: str
    tier: int = 0          # pickaxe tier needed for the drop and the stat (0: anything, even the hand)


#: block id -> Block; ids are stable (the renderer's texture table is indexed by them)
BLOCKS: dict[int, Block] = {
    1: Block("oak_log", (109, 85, 50), 12, "oak_log"),
    2: Block("stone", (125, 125, 125), 30, "cobblestone", 1),
    3: Block("coal_ore", (110, 110, 110), 34, "coal", 1),
    4: Block("iron_ore", (135, 125, 115), 40, "iron_ore", 2),
    5: Block("dirt", (134, 96, 67), 6, "dirt"),
    6: Block("sand", (219, 207, 163), 6, "sand"),
    7: Block("crafting_table", (150, 110, 60), 12, "crafting_table"),
    8: Block("furnace", (90, 90, 90), 30, "furnace", 1),
    9: Block("bedrock", (50, 50, 55), 10**9, ""),
    10: Block("diamond_ore", (120, 128, 128), 48, "diamond", 3),
    11: Block("obsidian", (22, 16, 34), 180, "obsidian", 4),
}
BLOCK_ID = {b.name: i for i, b in BLOCKS.items()}
ORE_SPECKLE = {"coal_ore": (25, 25, 25), "iron_ore": (216, 175, 147), "diamond_ore": (90, 230, 225),
               "obsidian": (70, 40, 100)}
TOOL_TIER = {"wooden_pickaxe": 1, "stone_pickaxe": 2, "iron_pickaxe": 3, "diamond_pickaxe": 4}
#: progress per attack step on a pickaxe block with the best pickaxe of this tier (the hand does 1)
PICKAXE_SPEED = {1: 3.0, 2: 3.0, 3: 4.0, 4: 6.0}
#: melee damage per hit of the best weapon held (the hand does 1)
WEAPON_DAMAGE = {"wooden_sword": 4, "stone_sword": 5, "iron_sword": 6, "diamond_sword": 7}

#: item colours for HUD icons and dropped-item sprites (every item the testbed can produce or hold)
ITEM_COLORS: dict[str, tuple[int, int, int]] = {
    "oak_log": (109, 85, 50), "oak_planks": (180, 144, 90), "stick": (130, 100, 60), "cobblestone": (110, 110, 110),
    "coal": (30, 30, 30), "charcoal": (60, 45, 35), "iron_ore": (216, 175, 147), "iron_ingot": (220, 220, 220),
    "dirt": (134, 96, 67), "sand": (219, 207, 163), "glass": (200, 230, 240), "crafting_table": (150, 110, 60),
    "furnace": (90, 90, 90), "wooden_pickaxe": (160, 120, 70), "stone_pickaxe": (140, 140, 140),
    "wooden_sword": (170, 130, 80), "beef": (200, 60, 60), "cooked_beef": (140, 70, 40), "porkchop": (240, 150, 150),
    "mutton": (190, 70, 70), "chicken": (240, 200, 180), "rotten_flesh": (120, 90, 60), "white_wool": (240, 240, 240),
    "feather": (250, 250, 250),
    "iron_pickaxe": (200, 200, 205), "diamond_pickaxe": (90, 230, 225), "diamond": (100, 240, 235),
    "obsidian": (22, 16, 34), "gold_ore": (220, 190, 90), "gold_ingot": (250, 215, 60), "coal_ore": (80, 80, 80),
    "potato": (200, 170, 90), "baked_potato": (210, 150, 60), "cooked_chicken": (200, 140, 80),
    "cooked_mutton": (150, 80, 50), "cooked_porkchop": (190, 120, 90), "wheat": (220, 200, 100),
    "bread": (190, 140, 70), "iron_sword": (210, 210, 215), "stone_sword": (150, 150, 150),
    "diamond_chestplate": (80, 220, 215), "diamond_boots": (70, 200, 200), "chest": (160, 110, 50),
    "white_bed": (230, 230, 230), "torch": (250, 200, 60), "wooden_shovel": (165, 125, 75),
    "wooden_axe": (155, 115, 65), "string": (235, 235, 235), "bone": (230, 230, 210), "arrow": (160, 160, 160),
    "gunpowder": (90, 90, 90),
}
FUEL = {"coal": 8, "charcoal": 8, "oak_planks": 2, "oak_log": 2}        # items smelted per fuel item
SMELTS = {"iron_ore": "iron_ingot", "oak_log": "charcoal", "sand": "glass", "beef": "cooked_beef",
          "gold_ore": "gold_ingot", "coal_ore": "coal", "potato": "baked_potato", "chicken": "cooked_chicken",
          "mutton": "cooked_mutton", "porkchop": "cooked_porkchop"}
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
    Recipe("torch", 4, (("coal", 1), ("stick", 1)), False),
    Recipe("wooden_pickaxe", 1, (("oak_planks", 3), ("stick", 2)), True),
    Recipe("stone_pickaxe", 1, (("cobblestone", 3), ("stick", 2)), True),
    Recipe("wooden_sword", 1, (("oak_planks", 2), ("stick", 1)), True),
    Recipe("furnace", 1, (("cobblestone", 8),), True),
    Recipe("stone_sword", 1, (("cobblestone", 2), ("stick", 1)), True),
    Recipe("wooden_shovel", 1, (("oak_planks", 1), ("stick", 2)), True),
    Recipe("wooden_axe", 1, (("oak_planks", 3), ("stick", 2)), True),
    Recipe("chest", 1, (("oak_planks", 8),), True),
    Recipe("white_bed", 1, (("white_wool", 3), ("oak_planks", 3)), True),
    Recipe("bread", 1, (("wheat", 3),), True),
    Recipe("iron_pickaxe", 1, (("iron_ingot", 3), ("stick", 2)), True),
    Recipe("iron_sword", 1, (("iron_ingot", 2), ("stick", 1)), True),
    Recipe("diamond_chestplate", 1, (("diamond", 8),), True),
    Recipe("diamond_boots", 1, (("diamond", 4),), True),
)
RECIPE_BY_OUTPUT = {r.output: r for r in RECIPES}


@dataclass(frozen=True)
class MobSpec:
    health: int
    speed: float           # cells per step
    drops: tuple[str, ...]
    rgb: tuple[int, int, int]
    width: float           # sprite size in blocks
    height: float
    behaviour: str         # "passive" | "melee" | "ranged" | "explode" (see ``mobs``)
    damage: int = 0        # per melee hit, per arrow, or at the centre of an explosion


MOBS: dict[str, MobSpec] = {
    "cow": MobSpec(10, 0.03, ("beef",), (90, 60, 40), 0.9, 1.3, "passive"),
    "pig": MobSpec(10, 0.03, ("porkchop",), (240, 160, 170), 0.9, 0.9, "passive"),
    "sheep": MobSpec(8, 0.03, ("mutton", "white_wool"), (230, 230, 230), 0.9, 1.2, "passive"),
    "chicken": MobSpec(4, 0.04, ("chicken", "feather"), (250, 250, 245), 0.5, 0.7, "passive"),
    "zombie": MobSpec(20, 0.045, ("rotten_flesh",), (70, 130, 70), 0.6, 1.9, "melee", 3),
    "spider": MobSpec(16, 0.06, ("string",), (60, 45, 45), 1.4, 0.9, "melee", 2),
    "skeleton": MobSpec(20, 0.04, ("bone", "arrow"), (200, 200, 200), 0.6, 1.9, "ranged", 3),
    "creeper": MobSpec(20, 0.04, ("gunpowder",), (60, 170, 60), 0.6, 1.7, "explode", 18),
}
