"""``study/runner``: a stage's marker is a ``StageRecord``, written once and skipped on the rerun."""

from __future__ import annotations

import json

import pytest

from prismatic_cab.study.runner import StageError, StageRecord, run_stage


def test_run_stage_writes_its_marker_once_and_skips_it_after(tmp_path):
    calls = []

    def body():
        calls.append(1)
        return [["python", "x.py", "--a", "1"]], {"n": 3}
    first = run_stage(tmp_path, "demo", body)
    marker = json.loads((tmp_path / "demo" / ".done").read_text())
    assert list(marker) == ["stage", "command", "started_at", "finished_at", "seconds", "summary"]
    assert marker["command"] == ["python x.py --a 1"] and marker["summary"] == {"n": 3}
    assert first == {**marker, "skipped": False}
    again = run_stage(tmp_path, "demo", body)
    assert again == {**marker, "skipped": True} and calls == [1]
    assert StageRecord.from_json(again, "demo").to_json() == marker


def test_a_marker_without_a_field_is_named():
    with pytest.raises(StageError, match=r"demo/\.done: missing field 'summary'"):
        StageRecord.from_json({"stage": "demo", "command": [], "seconds": 1.0}, "demo/.done")
    old = StageRecord.from_json({"stage": "demo", "command": [], "seconds": 1.0, "summary": {}}, "demo/.done")
    assert (old.started_at, old.finished_at, old.skipped) == (None, None, None)   # markers of older studies
