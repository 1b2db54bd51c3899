"""Atomic writes keep the old file when a write fails; rank-aware logging stays quiet off rank 0."""

from __future__ import annotations

import logging

import pytest

from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.util.io import atomic_write_json, atomic_write_text


def test_atomic_write_replaces_whole_files_and_leaves_no_temp(tmp_path):
    path = tmp_path / "out" / "a.json"
    atomic_write_json(path, {"x": 1})
    atomic_write_json(path, {"x": 2})
    assert path.read_text().strip().endswith("}") and '"x": 2' in path.read_text()
    assert [p.name for p in path.parent.iterdir()] == ["a.json"]


def test_failed_write_keeps_the_previous_content(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")

    class Boom:
        def encode(self, _):
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write_text(path, Boom())
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def test_overwatch_logs_on_rank_zero_only(monkeypatch, caplog):
    log = get_overwatch("test.overwatch")
    log._logger.propagate = True
    with caplog.at_level(logging.INFO, logger="test.overwatch"):
        monkeypatch.setenv("RANK", "1")
        log.info("hidden")
        log.info("shown everywhere", all_ranks=True)
        monkeypatch.setenv("RANK", "0")
        log.info("shown")
    messages = [r.getMessage() for r in caplog.records]
    assert messages == ["[rank 1] shown everywhere", "shown"]
