"""study/summaries.py: the bank, Single-SR and audit stage summaries round-trip and refuse a missing field."""

from __future__ import annotations

import pytest

from prismatic_cab.study.report import bank_section
from prismatic_cab.study.runner import StageError
from prismatic_cab.study.summaries import AuditSummary, SingleSRSummary, banks_from_json

BANKS = {"dev": {"episodes": 4, "event_rate_per_group": {"craft": {"episodes": 2, "events": 1, "event_rate": 0.5}}},
         "test": {"episodes": 4, "event_rate_per_group": {"craft": {"episodes": 2, "events": 0, "event_rate": 0.0},
                                                          "mine": {"episodes": 2, "events": 2, "event_rate": 1.0}}}}


def test_bank_summary_round_trips_in_split_order_and_feeds_the_report():
    banks = banks_from_json(BANKS, "stage banks: summary")
    assert list(banks) == ["dev", "test"] and {k: b.to_json() for k, b in banks.items()} == BANKS
    assert list(banks["test"].to_json()["event_rate_per_group"]["mine"]) == ["episodes", "events", "event_rate"]
    rows = bank_section(banks, ["craft", "mine"])
    assert rows[-2:] == ["| dev (4 episodes) | 1/2 (50.0%) | - |", "| test (4 episodes) | 0/2 (0.0%) | 2/2 (100.0%) |"]


def test_missing_fields_are_named():
    with pytest.raises(StageError, match=r"summary.test.event_rate_per_group.mine: missing field .events."):
        banks_from_json({"test": {"episodes": 1, "event_rate_per_group": {"mine": {"episodes": 1, "event_rate": 0}}}},
                        "stage banks: summary")
    with pytest.raises(StageError, match="stage e2_single: summary: missing field 'tasks'"):
        SingleSRSummary.from_json({"episodes": 3, "speed": None}, "stage e2_single: summary")
    audit = {"plots": ["a.png"], "cases": {"success": "test/x", "false_trigger": None}, "reliability": "r.png",
             "ece": 0.1}
    assert AuditSummary.from_json(audit, "a").to_json() == audit
    with pytest.raises(StageError, match="missing field 'cases'"):
        AuditSummary.from_json({k: v for k, v in audit.items() if k != "cases"}, "stage audit: summary")
