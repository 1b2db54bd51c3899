"""Expert skills in GUI screens: crafting a target (the recipe chain from what is at hand) and smelting.

Crafting opens the inventory (2x2 recipes) or walks to the crafting table (3x3 recipes), then
steers the cursor to each recipe button of the chain in turn (digging through a block that stands
between it and the station, stepping around another station). Smelting walks to the furnace,
fills input and fuel, waits (fidgeting with the cursor) and takes the product out.
"""

from __future__ import annotations

import numpy as np

from prismatic_cab.sim import gui as G
from prismatic_cab.sim.items import BLOCKS, RECIPE_BY_OUTPUT

RECIPE_STATIONS = ("crafting_table", "furnace")


def recipe_chain(target: str, inventory: dict[str, int]) -> list[str]:
    """Recipes to click, in order, to make ``target`` from what is (or will be) in the inventory."""
    inv, chain = dict(inventory), []

    def need(item: str, n: int) -> None:
        while inv.get(item, 0) < n:
            recipe = RECIPE_BY_OUTPUT.get(item)
            if recipe is None:
                return
            for ingredient, m in recipe.inputs:
                need(ingredient, m)
            for ingredient, m in recipe.inputs:
                inv[ingredient] = inv.get(ingredient, 0) - m
            inv[item] = inv.get(item, 0) + recipe.count
            chain.append(item)

    need(target, inv.get(target, 0) + 1)
    return chain


def open_screen(ex, a: dict, station: str | None) -> None:
    """Open the inventory (no station) or walk to the station and use it."""
    env = ex.env
    if env.gui is not None:
        a["inventory"] = int(not env.prev["inventory"])  # wrong screen: close it
        return
    if station is None:
        a["inventory"] = int(not env.prev["inventory"])
        return
    cell = ex._nearest_block(station)
    if cell is None:
        return  # the station is gone (e.g. blown up): nothing to do
    mob, looking_at = env._target()
    if looking_at == cell:
        a["use"] = int(not env.prev["use"])
        return
    there = ex._go(a, cell[0] + 0.5, cell[1] + 0.5, 2.0)
    if there and looking_at is not None and mob is None:  # a block between us and the station
        if BLOCKS[int(env.grid[looking_at])].name in RECIPE_STATIONS:
            ex.unstick = 16  # never break a workstation: step around it
        else:
            a["attack"] = 1


def craft(ex, a: dict, target: str) -> None:
    env = ex.env
    chain = recipe_chain(target, env.player.inventory)
    if not chain:
        return
    screen = "table" if any(RECIPE_BY_OUTPUT[c].needs_table for c in chain) else "inventory"
    if env.gui is None or env.gui.screen != screen:
        open_screen(ex, a, "crafting_table" if screen == "table" else None)
        ex.pause = int(ex.rng.integers(2, 8)) if a["inventory"] or a["use"] else 0  # taking the screen in
        return
    index = [r.output for r in G.recipes_for(screen)].index(chain[0])
    ex._click_at(a, G.button_rect(index))


def smelt(ex, a: dict, target: str) -> None:
    env = ex.env
    if env.gui is None or env.gui.screen != "furnace":
        open_screen(ex, a, "furnace")
        ex.pause = int(ex.rng.integers(2, 8)) if a["use"] else 0
        return
    furnace = env.furnaces[env.gui.furnace_cell]
    if furnace.output is not None:
        ex._click_at(a, G.SLOTS["output"])
    elif furnace.input is None:
        ex._click_at(a, G.SLOTS["input"])
    elif furnace.fuel is None and furnace.burn_left <= 0:
        ex._click_at(a, G.SLOTS["fuel"])
    elif ex.rng.random() < 0.2:  # wait, fidgeting with the cursor
        a["camera"] = np.array([ex.rng.normal(0, 1), ex.rng.normal(0, 1)])
