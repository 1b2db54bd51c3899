"""The banks' behaviour mixture (study/bank_mixture.py) and the event-share target it feeds (study/targets.py)."""

import json
from pathlib import Path

import numpy as np
import pytest

from prismatic_cab.eval.core.calibration_file import CalibrationEntry, CalibrationFile
from prismatic_cab.eval.core.scores_io import ScoreRecord
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.eval.detection.bank import Bank, BankEpisode
from prismatic_cab.study.bank_mixture import (
    EventCount,
    behaviour_deal,
    behaviour_label,
    e1_by_kind,
    e1_by_kind_section,
    event_share,
    mixture_section,
    per_behaviour,
    wilson_interval,
)
from prismatic_cab.study.targets import bank_target


def bank(split: str, episodes: list[tuple[str, int | None]]) -> Bank:
    """A bank of ``(behaviour, t_star)`` episodes (nothing on disk: the mixture reads the episode list only)."""
    return Bank(Path("/nowhere") / split, split, tuple(
        BankEpisode(f"{split}/mine-oak_log-{i:04d}", "mine:oak_log", "mine a log", i, b, t, 600)
        for i, (b, t) in enumerate(episodes)))


POOL_EPISODES = [("expert:0.4", 30), ("export:/s/exports/cab", None), ("expert:0.1", 12), ("expert:0.4", None),
                 ("export:/s/exports/binary", 300), ("export:/s/exports/cab", 7), ("export:/s/exports/cab", None)]


def test_each_behaviour_counts_its_own_episodes_and_events_in_the_tables_order():
    rates = per_behaviour(bank("test", POOL_EPISODES))
    assert list(rates) == ["expert:0.1", "expert:0.4", "binary", "cab"]   # experts by noise, then METHODS' order
    assert rates["expert:0.4"] == EventCount(1, 2) and rates["cab"] == EventCount(1, 3)
    assert rates["binary"] == EventCount(1, 1) and rates["expert:0.1"] == EventCount(1, 1)
    assert event_share(bank("test", POOL_EPISODES)) == EventCount(4, 7)
    assert behaviour_label("export:/a/b/exports/signed_distance") == "signed_distance"
    assert behaviour_label("expert:0") == "expert:0"


def test_the_deal_is_read_from_the_banks_own_file(tmp_path):
    (tmp_path / "bank.json").write_text(json.dumps({"settings": {"behaviour_deal": "round_robin_v1"}, "episodes": []}))
    assert behaviour_deal(Bank(tmp_path, "dev", ())) == "round_robin_v1"
    (tmp_path / "bank.json").write_text(json.dumps({"settings": {"seed": 0}, "episodes": []}))
    assert behaviour_deal(Bank(tmp_path, "dev", ())) is None   # built before the deal


def test_the_wilson_interval_matches_its_closed_form_values():
    low, high = wilson_interval(EventCount(5, 10))
    assert (low, high) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    low, high = wilson_interval(EventCount(0, 10))
    assert low == pytest.approx(0.0, abs=1e-12) and high == pytest.approx(0.2775, abs=1e-4)   # not below 0 at p = 0
    assert wilson_interval(EventCount(0, 0)) is None


def test_the_event_share_target_reads_the_band_and_its_ci():
    half = bank_target(EventCount(48, 96))
    assert half.met and half.ci_clears   # 50% [40.2, 59.8]: inside 40-60
    assert half.key == "test bank episodes with an event" and half.what.endswith("(48/96)")
    near = bank_target(EventCount(55, 96))
    assert near.met and near.ci_clears is False   # 57.3%, its CI reaches past 60
    low_side = bank_target(EventCount(42, 96))
    assert low_side.met and low_side.ci_clears is False   # 43.8%, its CI reaches below 40
    high = bank_target(EventCount(62, 96))
    assert high.met is False   # 64.6%: the published bank's kind, too many events
    assert bank_target(EventCount(36, 96)).met is False   # 37.5%: too few
    assert bank_target(EventCount(0, 0)).met is None


def test_the_section_shows_both_splits_the_subtotals_and_each_banks_always_fire_f1():
    dev = bank("dev", [("expert:0.1", 5), ("export:/s/exports/cab", None)])
    lines = mixture_section({"dev": dev, "test": bank("test", POOL_EPISODES)}, {"dev": None, "test": "round_robin_v1"})
    assert ("Behaviours -- dev: drawn independently per episode (a bank built before the deal); test: dealt "
            "round-robin from the pool, an equal mixture.") in lines[3]
    table = {line.split(" | ")[0].lstrip("| "): line for line in lines if line.startswith("| ")}
    assert table["binary"] == "| binary | - | 1/1 (100.0%) |"
    assert table["noised experts"] == "| noised experts | 1/1 (100.0%) | 2/3 (66.7%) |"
    assert table["trained policies and others"] == "| trained policies and others | 0/1 (0.0%) | 2/4 (50.0%) |"
    assert table["**all**"] == "| **all** | **1/2 (50.0%)** | **4/7 (57.1%)** |"
    # 2E / (2E + N): dev 2 / 3, test 8 / 11
    assert lines[-1] == "Always-fire F1 from p: dev 66.7; test 72.7."


def spike(at: list[int], length: int = 100) -> np.ndarray:
    s = np.zeros(length)
    s[at] = 1.0
    return s


def test_e1_by_behaviour_splits_table_1s_counts_by_who_played_the_episode():
    """A binary rule (fires where the score reaches 1) on six episodes: the hits and false completions land on the
    kind that played each one; a trigger only before the window is no hit (E1 counts a trigger in the window)."""
    played = [("expert:0.1", 50, [52]), ("expert:0.4", 50, [10]), ("expert:0.4", None, []),
              ("export:/s/exports/cab", 50, [40, 60]), ("export:/s/exports/binary", None, [5]),
              ("export:/s/exports/cab", None, [])]
    test = bank("test", [(b, t) for b, t, _ in played])
    records = [ScoreRecord("binary", e.recording, e.task, e.t_star, spike(at))
               for e, (_, _, at) in zip(test.episodes, played)]
    records.append(ScoreRecord("other", test.episodes[0].recording, "mine:oak_log", 50, spike([])))
    calibration = CalibrationFile(delta=5)
    calibration.add(CalibrationEntry("binary", SwitchRule("binary", 1.0, 1), "binary", None))
    calibration.add(CalibrationEntry("other", SwitchRule("binary", 1.0, 1), "binary", None))
    by = e1_by_kind(records, calibration, test, ["binary"])["binary"]
    experts, policies = by["noised experts"], by["trained policies"]
    assert experts.hits == EventCount(1, 2) and experts.false == EventCount(0, 1)   # the spike at 10 is premature
    assert policies.hits == EventCount(0, 1) and policies.false == EventCount(1, 2)   # 40 and 60: both outside +-5
    calibration.delta = 10
    wide = e1_by_kind(records, calibration, test, ["binary"])["binary"]["trained policies"]
    assert wide.hits == EventCount(1, 1)   # with delta 10 the spike at 60 is in the window
    stranger = [*records, ScoreRecord("binary", "test/mine-oak_log-9999", "mine:oak_log", None, spike([]))]
    with pytest.raises(ValueError, match="'test/mine-oak_log-9999' of the binary scores is not in the bank"):
        e1_by_kind(stranger, calibration, test, ["binary"])
    lines = e1_by_kind_section({"binary": by})
    assert lines[-1] == "| binary | 1/2 (50.0%) | 0/1 (0.0%) | 0/1 (0.0%) | 1/2 (50.0%) |"
