"""GUI screens (inventory crafting, crafting table, furnace): layout in recorder screen pixels and clicks.

Crafting is done by moving the cursor onto a recipe button and clicking it; smelting by clicking
the furnace's input and fuel slots, waiting, and clicking the output slot. Coordinates are in the
recorder's 1280x720 screen space (the jsonl's ``mouse.x``/``mouse.y``), so the cursor the agent
steers is the one VPT records.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from prismatic_cab.sim.items import FUEL, RECIPES, SMELT_STEPS, SMELTS, Recipe

SCREEN = (1280, 720)
PANEL = (240, 100, 1040, 620)                # x0, y0, x1, y1
# recipe buttons: a grid of BUTTON_COLS columns, filled row by row, above the inventory display
BUTTON_X0, BUTTON_Y0, BUTTON_W, BUTTON_H, BUTTON_DX, BUTTON_DY, BUTTON_COLS = 560, 120, 150, 44, 158, 50, 3
SLOTS = {"input": (400, 170, 480, 250), "fuel": (400, 330, 480, 410), "output": (640, 240, 740, 340)}
INVENTORY_GRID = (270, 430, 58)              # x0, y0, slot size (9 x 3 display grid)


def recipes_for(screen: str) -> tuple[Recipe, ...]:
    return tuple(r for r in RECIPES if screen == "table" or not r.needs_table)


def button_rect(index: int) -> tuple[int, int, int, int]:
    row, col = divmod(index, BUTTON_COLS)
    x, y = BUTTON_X0 + col * BUTTON_DX, BUTTON_Y0 + row * BUTTON_DY
    return x, y, x + BUTTON_W, y + BUTTON_H


def inside(rect, x: float, y: float) -> bool:
    return rect[0] <= x < rect[2] and rect[1] <= y < rect[3]


def center(rect) -> tuple[float, float]:
    return (rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2


@dataclass
class FurnaceState:
    input: tuple[str, int] | None = None
    fuel: tuple[str, int] | None = None
    output: tuple[str, int] | None = None
    burn_left: int = 0            # items the current fuel can still smelt
    progress: int = 0             # steps into the current item

    def tick(self) -> None:
        if self.input is None:
            self.progress = 0
            return
        if self.burn_left <= 0 and self.fuel is not None:
            item, n = self.fuel
            self.burn_left = FUEL[item]
            self.fuel = (item, n - 1) if n > 1 else None
        if self.burn_left <= 0:
            return
        self.progress += 1
        if self.progress >= SMELT_STEPS:
            item, n = self.input
            product = SMELTS[item]
            self.output = (product, (self.output[1] if self.output else 0) + 1)
            self.input = (item, n - 1) if n > 1 else None
            self.burn_left -= 1
            self.progress = 0


@dataclass
class GuiState:
    screen: str                   # "inventory" | "table" | "furnace"
    furnace_cell: tuple[int, int] | None = None
    cursor: list[float] = field(default_factory=lambda: [640.0, 360.0])


def click(gui: GuiState, inventory: dict[str, int], furnace: FurnaceState | None, stats: dict) -> str | None:
    """Apply a left click at the cursor; returns what happened (for tests), or None."""
    x, y = gui.cursor
    if gui.screen in ("inventory", "table"):
        for i, recipe in enumerate(recipes_for(gui.screen)):
            if inside(button_rect(i), x, y):
                if all(inventory.get(item, 0) >= n for item, n in recipe.inputs):
                    for item, n in recipe.inputs:
                        inventory[item] -= n
                        if not inventory[item]:
                            del inventory[item]
                    inventory[recipe.output] = inventory.get(recipe.output, 0) + recipe.count
                    stats["craft_item"][recipe.output] = stats["craft_item"].get(recipe.output, 0) + recipe.count
                    return f"crafted {recipe.output}"
                return f"missing ingredients for {recipe.output}"
        return None
    assert furnace is not None
    if inside(SLOTS["input"], x, y) and furnace.input is None:
        item = next((i for i in SMELTS if inventory.get(i) and not (i in FUEL and _only_fuel(inventory, i))), None)
        if item:
            furnace.input = (item, inventory.pop(item))
            return f"input {item}"
    if inside(SLOTS["fuel"], x, y) and furnace.fuel is None:
        item = next((i for i in FUEL if inventory.get(i)), None)
        if item:
            furnace.fuel = (item, inventory.pop(item))
            return f"fuel {item}"
    if inside(SLOTS["output"], x, y) and furnace.output is not None:
        item, n = furnace.output
        furnace.output = None
        inventory[item] = inventory.get(item, 0) + n
        stats["craft_item"][item] = stats["craft_item"].get(item, 0) + n  # counted when taken out, as in Minecraft
        return f"took {item}"
    return None


def _only_fuel(inventory: dict[str, int], item: str) -> bool:
    """Prefer smelting a non-fuel item when both kinds are present (oak logs are both)."""
    return any(inventory.get(other) for other in SMELTS if other != item and other not in FUEL)
