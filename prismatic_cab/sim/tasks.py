"""Testbed tasks: success stat (from the shared task registry) and the task-critical initial conditions.

Critical conditions are fixed per task (what must be in the inventory, which workstation stands
near the spawn, which mobs exist); everything else -- layout, positions, headings, colours' noise,
mob wander -- comes from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from prismatic_cab.data.tasks import Task, get_task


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


def _t(task_id: str, **kw) -> SimTask:
    return SimTask(get_task(task_id), **kw)


_SPECS = [
    _t("mine:oak_log", blocks={"oak_log": 8}),
    _t("mine:stone", inventory={"wooden_pickaxe": 1}, blocks={"stone": 10}),
    _t("mine:coal_ore", inventory={"wooden_pickaxe": 1}, blocks={"coal_ore": 5}),
    _t("mine:iron_ore", inventory={"stone_pickaxe": 1}, blocks={"iron_ore": 5}),
    _t("mine:dirt", blocks={"dirt": 8}),
    _t("mine:sand", blocks={"sand": 8}),
    _t("combat:cow", mobs={"cow": 3, "pig": 1}),
    _t("combat:pig", mobs={"pig": 3, "sheep": 1}),
    _t("combat:sheep", mobs={"sheep": 3, "cow": 1}),
    _t("combat:chicken", mobs={"chicken": 3, "pig": 1}),
    _t("combat:zombie", inventory={"wooden_sword": 1}, mobs={"zombie": 1, "cow": 1}),
    _t("craft:oak_planks", inventory={"oak_log": 2}),
    _t("craft:stick", inventory={"oak_planks": 4}),
    _t("craft:crafting_table", inventory={"oak_planks": 4}),
    _t("craft:wooden_pickaxe", inventory={"oak_planks": 3, "stick": 2}, stations=("crafting_table",)),
    _t("craft:stone_pickaxe", inventory={"cobblestone": 3, "stick": 2}, stations=("crafting_table",)),
    _t("craft:furnace", inventory={"cobblestone": 8}, stations=("crafting_table",)),
    _t("smelt:iron_ingot", inventory={"iron_ore": 1, "coal": 1}, stations=("furnace",)),
    _t("smelt:charcoal", inventory={"oak_log": 1, "oak_planks": 2}, stations=("furnace",)),
    _t("smelt:glass", inventory={"sand": 1, "coal": 1}, stations=("furnace",)),
    _t("smelt:cooked_beef", inventory={"beef": 1, "coal": 1}, stations=("furnace",)),
]
SIM_TASKS: dict[str, SimTask] = {s.task_id: s for s in _SPECS}
TASKS: tuple[str, ...] = tuple(SIM_TASKS)

#: composites the arena supports: (A, B) and the joint initial conditions
COMPOSITES: dict[tuple[str, str], SimTask] = {
    ("mine:oak_log", "craft:crafting_table"): _t("mine:oak_log", blocks={"oak_log": 8}),
    ("mine:stone", "craft:furnace"): _t("mine:stone", inventory={"wooden_pickaxe": 1, "cobblestone": 7},
                                        stations=("crafting_table",), blocks={"stone": 10}),
    ("mine:iron_ore", "smelt:iron_ingot"): _t("mine:iron_ore", inventory={"stone_pickaxe": 1, "coal": 1},
                                              stations=("furnace",), blocks={"iron_ore": 5}),
    ("combat:cow", "smelt:cooked_beef"): _t("combat:cow", inventory={"coal": 1}, stations=("furnace",),
                                            mobs={"cow": 3}),
}


def resolve(tasks: str | list[str] | tuple[str, ...]) -> tuple[list[SimTask], SimTask]:
    """(the subtasks in order, the spec whose conditions start the episode)."""
    ids = [tasks] if isinstance(tasks, str) else list(tasks)
    for t in ids:
        if t not in SIM_TASKS:
            raise ValueError(f"unknown testbed task {t!r}; expected one of {list(TASKS)}")
    if len(ids) == 1:
        return [SIM_TASKS[ids[0]]], SIM_TASKS[ids[0]]
    key = tuple(ids)
    if key not in COMPOSITES:
        raise ValueError(f"unsupported composite {ids}; supported: {[list(k) for k in COMPOSITES]}")
    return [SIM_TASKS[t] for t in ids], COMPOSITES[key]
