"""First-success events: relative to the episode start, first increase only, optional session stitching."""

from __future__ import annotations

import numpy as np

from prismatic_cab.conf.data import CropConfig
from prismatic_cab.data.crops import event_crop
from prismatic_cab.data.events import CounterTrack, Event, resolve_events
from prismatic_cab.data.tasks import COMPOSITES, TASKS, get_task


def track(values):
    return CounterTrack.from_series(np.array(values))


def test_first_increase_over_a_non_zero_start_and_repeated_increments():
    tr = track([3, 3, 3, 4, 4, 5, 6])
    assert tr.first_above(3) == 3
    assert resolve_events({"r": {"mine:dirt": tr}}) == [Event("r", "mine:dirt", 3)]
    assert resolve_events({"r": {"mine:dirt": track([7, 7, 7])}}) == []


def test_stitched_sessions_use_the_session_start_and_report_one_event():
    tracks = {  # second segment starts above the session's first value: the event happened at its line 0
        "v7/ann-s9-20220101-100000": {"mine:dirt": track([1, 1, 1])},
        "v7/ann-s9-20220101-100500": {"mine:dirt": track([2, 2, 3])},
        "v7/ann-s9-20220101-101000": {"mine:dirt": track([3, 4, 4])},
    }
    assert resolve_events(tracks, stitch=True) == [Event("v7/ann-s9-20220101-100500", "mine:dirt", 0)]
    unstitched = resolve_events(tracks, stitch=False)
    assert [(e.recording[-6:], e.t_star) for e in unstitched] == [("100500", 2), ("101000", 1)]


def test_crops_are_asymmetric_and_clipped():
    cfg = CropConfig(pre_event=200, bpt_window=20, post_buffer=10, context_frames=4, chunk_len=6)
    c = event_crop(500, 2000, cfg)
    assert (c.decision_lo, c.decision_hi, c.start, c.stop) == (300, 530, 297, 536)
    c = event_crop(50, 60, cfg)
    assert (c.decision_lo, c.decision_hi, c.start, c.stop) == (0, 59, 0, 60)


def test_task_registry():
    singles = [t for t in TASKS.values() if t.single]
    assert len(singles) == 32 and {t.group for t in singles} == {"craft", "combat", "mine", "smelt"}
    assert all(sum(t.group == g for t in singles) == 8 for g in ("craft", "combat", "mine", "smelt"))
    assert len(COMPOSITES) == 18 and all(a in TASKS and b in TASKS for a, b in COMPOSITES)
    assert get_task("mine:oak_log").stat_key == "minecraft.mine_block:minecraft.oak_log"
    assert get_task("combat:cow").stat_key == "minecraft.kill_entity:minecraft.cow"
    assert get_task("smelt:iron_ingot").stat_key == "minecraft.craft_item:minecraft.iron_ingot"
    assert get_task("smelt:coal_from_smelting").stat_key == "minecraft.craft_item:minecraft.coal"
    assert get_task("mine:oak_log").instructions[0] == "Mine an oak log."
    assert all(len(set(t.instructions)) >= 3 for t in TASKS.values())
