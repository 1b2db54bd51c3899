"""Task registry: the paper's 32 single tasks, the composite routines' subtasks and their success stats.

Ids are ``group:target``. Success is the first increase of one cumulative stat (MineStudio /
JarvisVLA): ``mine_block`` for mining, ``kill_entity`` for combat, and ``craft_item`` of the
*product* for crafting and smelting (JarvisVLA judges "smelt an iron ingot" as
``craft_item:iron_ingot``). Instructions are JarvisVLA-style paraphrases; one is chosen per
example deterministically from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

GROUPS = ("craft", "combat", "mine", "smelt")
_STAT_TYPE = {"mine": "mine_block", "combat": "kill_entity", "craft": "craft_item", "smelt": "craft_item"}

_TEMPLATES = {
    "mine": ("Mine {a}.", "Collect {a}.", "Dig up {a} and pick it up.", "Break {a} block."),
    "combat": ("Kill {a}.", "Hunt {a}.", "Defeat {a}.", "Attack {a} until it dies."),
    "craft": ("Craft {a}.", "Make {a}.", "Use the crafting interface to make {a}.", "Craft {a} from your inventory."),
    "smelt": ("Smelt {a}.", "Use a furnace to make {a}.", "Cook {a} in the furnace.", "Produce {a} by smelting."),
}

# target -> (display name with article, product item for smelting when it differs from the target)
_SINGLE = {
    "combat": ["zombie", "spider", "skeleton", "sheep", "pig", "creeper", "cow", "chicken"],
    "mine": ["oak_log", "stone", "coal_ore", "iron_ore", "diamond_ore", "dirt", "sand", "obsidian"],
    "craft": ["bread", "crafting_table", "furnace", "stick", "iron_pickaxe", "iron_sword", "diamond_chestplate",
              "diamond_boots"],
    "smelt": ["iron_ingot", "gold_ingot", "coal_from_smelting", "charcoal", "glass", "baked_potato", "cooked_beef",
              "cooked_chicken"],
}
_COMPOSITE_ONLY = {
    "craft": ["oak_planks", "chest", "white_bed", "torch", "wooden_pickaxe", "wooden_shovel", "stone_pickaxe",
              "stone_sword", "wooden_sword", "wooden_axe"],
    "smelt": ["cooked_mutton", "cooked_porkchop"],
}
_PRODUCT = {"coal_from_smelting": "coal"}
_DISPLAY = {"coal_from_smelting": "coal", "oak_planks": "oak planks", "glass": "glass", "charcoal": "charcoal",
            "cooked_beef": "cooked beef", "cooked_mutton": "cooked mutton", "bread": "bread", "dirt": "dirt",
            "sand": "sand", "stone": "stone", "obsidian": "obsidian", "cooked_porkchop": "a cooked porkchop"}
_MASS_NOUNS = {"coal", "oak planks", "glass", "charcoal", "cooked beef", "cooked mutton", "bread", "dirt", "sand",
               "stone", "obsidian"}

#: The 18 ordered composite routines (A then B) of the paper's Appendix.
COMPOSITES: tuple[tuple[str, str], ...] = (
    ("mine:oak_log", "craft:crafting_table"), ("mine:oak_log", "craft:stick"), ("mine:stone", "craft:furnace"),
    ("mine:stone", "craft:stone_pickaxe"), ("mine:stone", "craft:stone_sword"),
    ("mine:coal_ore", "smelt:baked_potato"), ("mine:oak_log", "smelt:charcoal"), ("mine:sand", "smelt:glass"),
    ("mine:iron_ore", "smelt:iron_ingot"),
    ("combat:cow", "smelt:cooked_beef"), ("combat:chicken", "smelt:cooked_chicken"),
    ("combat:sheep", "smelt:cooked_mutton"), ("combat:pig", "smelt:cooked_porkchop"),
    ("craft:oak_planks", "craft:chest"), ("craft:oak_planks", "craft:white_bed"), ("craft:stick", "craft:torch"),
    ("craft:stick", "craft:wooden_pickaxe"), ("craft:stick", "craft:wooden_shovel"),
)


@dataclass(frozen=True)
class Task:
    task_id: str                 # "group:target"
    group: str
    target: str
    stat_key: str                # e.g. "minecraft.mine_block:minecraft.oak_log"
    instructions: tuple[str, ...]
    single: bool                 # one of the 32 single tasks (else composite-only)

    @property
    def stat_type(self) -> str:
        return self.stat_key.split(":")[0].removeprefix("minecraft.")

    @property
    def stat_item(self) -> str:
        return self.stat_key.split(":")[1].removeprefix("minecraft.")


def _with_article(target: str) -> str:
    name = _DISPLAY.get(target, target.replace("_", " "))
    if name in _MASS_NOUNS or name.startswith(("a ", "an ")):
        return "some " + name if name in _MASS_NOUNS else name
    return ("an " if name[0] in "aeiou" else "a ") + name


def _make(group: str, target: str, single: bool) -> Task:
    product = _PRODUCT.get(target, target)
    stat = f"minecraft.{_STAT_TYPE[group]}:minecraft.{product}"
    phrases = tuple(t.format(a=_with_article(target)) for t in _TEMPLATES[group])
    return Task(f"{group}:{target}", group, target, stat, phrases, single)


def _build_registry() -> dict[str, Task]:
    tasks = {}
    for group in GROUPS:
        for target in _SINGLE[group]:
            tasks[f"{group}:{target}"] = _make(group, target, True)
        for target in _COMPOSITE_ONLY.get(group, []):
            tasks[f"{group}:{target}"] = _make(group, target, False)
    missing = {t for pair in COMPOSITES for t in pair} - set(tasks)
    if missing:
        raise RuntimeError(f"composite routines name unregistered subtasks: {sorted(missing)}")
    return tasks


TASKS: dict[str, Task] = _build_registry()


def get_task(task_id: str) -> Task:
    if task_id not in TASKS:
        raise ValueError(f"unknown task {task_id!r}; expected 'group:target', one of {sorted(TASKS)}")
    return TASKS[task_id]


def resolve_tasks(task_ids: list[str] | tuple[str, ...] | None) -> list[Task]:
    """The named tasks (all registered ones when empty), in a stable order."""
    return [get_task(t) for t in (task_ids or sorted(TASKS))]
