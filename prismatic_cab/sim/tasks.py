"""Testbed tasks: success stat (from the shared task registry), task-critical initial conditions, cues.

Every registered task -- the paper's 32 singles and the 12 composite-only subtasks -- is playable
alone, and all 18 composite routines are playable with joint initial conditions. Critical
conditions are fixed per task (what must be in the inventory, which workstation stands near the
spawn, which mobs and blocks exist); everything else -- layout, positions, headings, mob wander --
comes from the seed.

Each task also documents the evidence the paper's phenomena rest on (``Cues``):

- *anticipatory*: visible before the first-success event (cracks, a mob's red flash and
  knock-back, a creeper's fuse flash, the furnace's progress arrow);
- *confirmatory*: visible only after it (the item in the hotbar/inventory grid, a furnace
  output, a mob gone and its drops);
- *delayed/subtle*: where the event is hard to see or late relative to what causes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from prismatic_cab.data.tasks import COMPOSITES as REGISTRY_COMPOSITES
from prismatic_cab.data.tasks import TASKS as REGISTRY
from prismatic_cab.data.tasks import Task, get_task


@dataclass(frozen=True)
class Cues:
    anticipatory: str
    confirmatory: str
    delayed: str = ""


_GROUP_CUES = {
    "mine": Cues("the target block cracks in 10 growing stages while attacked",
                 "the block vanishes, its item pops out and is picked up (hotbar count)"),
    "combat": Cues("each hit flashes the mob red and knocks it back",
                   "the mob disappears and its drops pop out"),
    "craft": Cues("the cursor travels to the recipe button, green once the ingredients are there",
                  "the product appears in the inventory grid and the hotbar, ingredients shrink",
                  "the event is one click inside a GUI; only icons and counts change"),
    "smelt": Cues("the progress arrow fills over 24 steps with the flame lit",
                  "the product moves from the output slot to the inventory grid and hotbar",
                  "the stat counts when the product is taken out, not when it is smelted"),
}

#: per-task additions to the group cues (appended to the matching field)
_TASK_CUES = {
    "mine:iron_ore": Cues("", "", "a wooden pickaxe would break it without a drop or a stat"),
    "mine:diamond_ore": Cues("", "", "an iron pickaxe is needed: a weaker one breaks it with no drop and no stat"),
    "mine:obsidian": Cues("a long crack build-up (30 steps with the diamond pickaxe)", "",
                          "only a diamond pickaxe harvests it; the event comes late after a long, slow cue, "
                          "and any interruption of the attack restarts it"),
    "mine:dirt": Cues("", "", "soft: six steps of cracks, the event follows the first hit closely"),
    "mine:sand": Cues("", "", "soft: six steps of cracks, the event follows the first hit closely"),
    "combat:zombie": Cues("the player's hearts drop as it hits back", ""),
    "combat:spider": Cues("a low, fast mob; the player's hearts drop as it bites", ""),
    "combat:skeleton": Cues("arrows fly at the player and hearts drop; it backs away and strafes", "",
                            "it keeps its distance, so the kill comes after a chase"),
    "combat:creeper": Cues("its fuse makes it flash white and swell; an explosion hurts and ends the task", "",
                           "an explosion removes it without a kill: the event can be lost for good"),
    "combat:chicken": Cues("", "", "small and fast; dies after one or two hits (little warning)"),
    "smelt:charcoal": Cues("", "", "the log is both input and fuel; planks are the fuel here"),
    "smelt:coal_from_smelting": Cues("", "", "input (coal ore) and product (coal) look alike in the GUI"),
}


def _cues(task: Task) -> Cues:
    base, extra = _GROUP_CUES[task.group], _TASK_CUES.get(task.task_id, Cues("", ""))
    join = lambda a, b: "; ".join(x for x in (a, b) if x)  # noqa: E731
    return Cues(join(base.anticipatory, extra.anticipatory), join(base.confirmatory, extra.confirmatory),
                join(base.delayed, extra.delayed))


@dataclass(frozen=True)
class SimTask:
    task: Task
    inventory: dict[str, int] = field(default_factory=dict)
    stations: tuple[str, ...] = ()           # blocks placed within reach of the spawn
    mobs: dict[str, int] = field(default_factory=dict)
    blocks: dict[str, int] = field(default_factory=dict)   # at least this many of each block in the arena

    @property
    def task_id(self) -> str:
        return self.task.task_id

    @property
    def cues(self) -> Cues:
        return _cues(self.task)


def _t(task_id: str, **kw) -> SimTask:
    return SimTask(get_task(task_id), **kw)


TABLE, FURNACE = ("crafting_table",), ("furnace",)
_SPECS = [
    # mine: the right pickaxe tier is the critical condition of every ore
    _t("mine:oak_log", blocks={"oak_log": 8}),
    _t("mine:stone", inventory={"wooden_pickaxe": 1}, blocks={"stone": 10}),
    _t("mine:coal_ore", inventory={"wooden_pickaxe": 1}, blocks={"coal_ore": 5}),
    _t("mine:iron_ore", inventory={"stone_pickaxe": 1}, blocks={"iron_ore": 5}),
    _t("mine:dirt", blocks={"dirt": 8}),
    _t("mine:sand", blocks={"sand": 8}),
    _t("mine:diamond_ore", inventory={"iron_pickaxe": 1}, blocks={"diamond_ore": 4}),
    _t("mine:obsidian", inventory={"diamond_pickaxe": 1}, blocks={"obsidian": 4}),
    # combat: the target plus a distractor; hostile targets come with a sword
    _t("combat:cow", mobs={"cow": 3, "pig": 1}),
    _t("combat:pig", mobs={"pig": 3, "sheep": 1}),
    _t("combat:sheep", mobs={"sheep": 3, "cow": 1}),
    _t("combat:chicken", mobs={"chicken": 3, "pig": 1}),
    _t("combat:zombie", inventory={"wooden_sword": 1}, mobs={"zombie": 1, "cow": 1}),
    _t("combat:spider", inventory={"stone_sword": 1}, mobs={"spider": 1, "pig": 1}),
    _t("combat:skeleton", inventory={"iron_sword": 1}, mobs={"skeleton": 1, "sheep": 1}),
    _t("combat:creeper", inventory={"iron_sword": 1}, mobs={"creeper": 1, "cow": 1}),
    # craft: the ingredients, and a crafting table for 3x3 recipes
    _t("craft:oak_planks", inventory={"oak_log": 2}),
    _t("craft:stick", inventory={"oak_planks": 4}),
    _t("craft:crafting_table", inventory={"oak_planks": 4}),
    _t("craft:torch", inventory={"stick": 1, "coal": 1}),
    _t("craft:wooden_pickaxe", inventory={"oak_planks": 3, "stick": 2}, stations=TABLE),
    _t("craft:stone_pickaxe", inventory={"cobblestone": 3, "stick": 2}, stations=TABLE),
    _t("craft:furnace", inventory={"cobblestone": 8}, stations=TABLE),
    _t("craft:wooden_sword", inventory={"oak_planks": 2, "stick": 1}, stations=TABLE),
    _t("craft:stone_sword", inventory={"cobblestone": 2, "stick": 1}, stations=TABLE),
    _t("craft:wooden_shovel", inventory={"oak_planks": 1, "stick": 2}, stations=TABLE),
    _t("craft:wooden_axe", inventory={"oak_planks": 3, "stick": 2}, stations=TABLE),
    _t("craft:chest", inventory={"oak_planks": 8}, stations=TABLE),
    _t("craft:white_bed", inventory={"white_wool": 3, "oak_planks": 3}, stations=TABLE),
    _t("craft:bread", inventory={"wheat": 3}, stations=TABLE),
    _t("craft:iron_pickaxe", inventory={"iron_ingot": 3, "stick": 2}, stations=TABLE),
    _t("craft:iron_sword", inventory={"iron_ingot": 2, "stick": 1}, stations=TABLE),
    _t("craft:diamond_chestplate", inventory={"diamond": 8}, stations=TABLE),
    _t("craft:diamond_boots", inventory={"diamond": 4}, stations=TABLE),
    # smelt: input + fuel and a furnace
    _t("smelt:iron_ingot", inventory={"iron_ore": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:gold_ingot", inventory={"gold_ore": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:coal_from_smelting", inventory={"coal_ore": 1, "charcoal": 1}, stations=FURNACE),
    _t("smelt:charcoal", inventory={"oak_log": 1, "oak_planks": 2}, stations=FURNACE),
    _t("smelt:glass", inventory={"sand": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:baked_potato", inventory={"potato": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:cooked_beef", inventory={"beef": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:cooked_chicken", inventory={"chicken": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:cooked_mutton", inventory={"mutton": 1, "coal": 1}, stations=FURNACE),
    _t("smelt:cooked_porkchop", inventory={"porkchop": 1, "coal": 1}, stations=FURNACE),
]
SIM_TASKS: dict[str, SimTask] = {s.task_id: s for s in _SPECS}
#: every playable task id, registry order: the paper's 32 singles and the 12 composite-only subtasks
TASKS: tuple[str, ...] = tuple(t for t in REGISTRY if t in SIM_TASKS)
SINGLE_TASKS: tuple[str, ...] = tuple(t for t in TASKS if REGISTRY[t].single)
SUBTASKS: tuple[str, ...] = tuple(t for t in TASKS if not REGISTRY[t].single)

#: all 18 composite routines of the registry: (A, B) -> the joint initial conditions. A's outcome
#: is B's missing ingredient; B's other ingredients, its station and A's tool are given.
COMPOSITES: dict[tuple[str, str], SimTask] = {
    ("mine:oak_log", "craft:crafting_table"): _t("mine:oak_log", blocks={"oak_log": 8}),
    ("mine:oak_log", "craft:stick"): _t("mine:oak_log", blocks={"oak_log": 8}),
    ("mine:stone", "craft:furnace"): _t("mine:stone", inventory={"wooden_pickaxe": 1, "cobblestone": 7},
                                        stations=TABLE, blocks={"stone": 10}),
    ("mine:stone", "craft:stone_pickaxe"): _t("mine:stone", inventory={"wooden_pickaxe": 1, "cobblestone": 2,
                                                                       "stick": 2},
                                              stations=TABLE, blocks={"stone": 10}),
    ("mine:stone", "craft:stone_sword"): _t("mine:stone", inventory={"wooden_pickaxe": 1, "cobblestone": 1,
                                                                     "stick": 1}, stations=TABLE, blocks={"stone": 10}),
    ("mine:coal_ore", "smelt:baked_potato"): _t("mine:coal_ore", inventory={"wooden_pickaxe": 1, "potato": 1},
                                                stations=FURNACE, blocks={"coal_ore": 5}),
    ("mine:oak_log", "smelt:charcoal"): _t("mine:oak_log", inventory={"coal": 1}, stations=FURNACE,
                                           blocks={"oak_log": 8}),
    ("mine:sand", "smelt:glass"): _t("mine:sand", inventory={"coal": 1}, stations=FURNACE, blocks={"sand": 8}),
    ("mine:iron_ore", "smelt:iron_ingot"): _t("mine:iron_ore", inventory={"stone_pickaxe": 1, "coal": 1},
                                              stations=FURNACE, blocks={"iron_ore": 5}),
    ("combat:cow", "smelt:cooked_beef"): _t("combat:cow", inventory={"coal": 1}, stations=FURNACE,
                                            mobs={"cow": 3}),
    ("combat:chicken", "smelt:cooked_chicken"): _t("combat:chicken", inventory={"coal": 1}, stations=FURNACE,
                                                   mobs={"chicken": 3}),
    ("combat:sheep", "smelt:cooked_mutton"): _t("combat:sheep", inventory={"coal": 1}, stations=FURNACE,
                                                mobs={"sheep": 3}),
    ("combat:pig", "smelt:cooked_porkchop"): _t("combat:pig", inventory={"coal": 1}, stations=FURNACE,
                                                mobs={"pig": 3}),
    ("craft:oak_planks", "craft:chest"): _t("craft:oak_planks", inventory={"oak_log": 2}, stations=TABLE),
    ("craft:oak_planks", "craft:white_bed"): _t("craft:oak_planks", inventory={"oak_log": 1, "white_wool": 3},
                                                stations=TABLE),
    ("craft:stick", "craft:torch"): _t("craft:stick", inventory={"oak_planks": 2, "coal": 1}),
    ("craft:stick", "craft:wooden_pickaxe"): _t("craft:stick", inventory={"oak_planks": 5}, stations=TABLE),
    ("craft:stick", "craft:wooden_shovel"): _t("craft:stick", inventory={"oak_planks": 3}, stations=TABLE),
}


def _check_coverage() -> None:
    missing = sorted(set(REGISTRY) - set(SIM_TASKS))
    if missing:
        raise RuntimeError(f"registry tasks without a testbed spec: {missing}")
    if set(COMPOSITES) != set(REGISTRY_COMPOSITES):
        raise RuntimeError(f"testbed composites differ from the registry's: "
                           f"{sorted(set(COMPOSITES) ^ set(REGISTRY_COMPOSITES))}")


_check_coverage()


def resolve(tasks: str | list[str] | tuple[str, ...]) -> tuple[list[SimTask], SimTask]:
    """(the subtasks in order, the spec whose conditions start the episode)."""
    ids = [tasks] if isinstance(tasks, str) else list(tasks)
    for t in ids:
        if t not in SIM_TASKS:
            raise ValueError(f"unknown testbed task {t!r}; expected one of {list(SIM_TASKS)}")
    if len(ids) == 1:
        return [SIM_TASKS[ids[0]]], SIM_TASKS[ids[0]]
    key = tuple(ids)
    if key not in COMPOSITES:
        raise ValueError(f"unsupported composite {ids}; supported: {[list(k) for k in COMPOSITES]}")
    return [SIM_TASKS[t] for t in ids], COMPOSITES[key]
