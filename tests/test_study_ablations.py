"""``study/ablations``: row scores merged under ``<row>/full``, and the ablation E1's commands (no subprocess)."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.eval.core.scores_io import ScoreFileError, ScoreRecord, read_scores, write_scores
from prismatic_cab.study import ablations
from prismatic_cab.study.presets import get_preset


def scores(path, methods, episodes=("e0", "e1")):
    return write_scores(path, [ScoreRecord(m, e, "craft:stick", None, np.full(3, k + i, dtype=float))
                               for k, m in enumerate(methods) for i, e in enumerate(episodes)])


def test_merge_keeps_one_method_per_part_renamed_to_its_row(tmp_path):
    main = scores(tmp_path / "main.jsonl", ("cab/full", "binary", "cab/before"))
    k40 = scores(tmp_path / "k40.jsonl", ("K40/full",))
    n = ablations._merge_scores([("main", main, "cab/full"), ("K40", k40, "K40/full")], tmp_path / "m.jsonl")
    got = read_scores(tmp_path / "m.jsonl")
    assert n == 4 and [(r.method, r.episode) for r in got] == [("main/full", "e0"), ("main/full", "e1"),
                                                                ("K40/full", "e0"), ("K40/full", "e1")]
    np.testing.assert_array_equal(got[1].scores, read_scores(main)[1].scores)


def test_merge_refuses_a_bad_line_naming_it(tmp_path):
    main = scores(tmp_path / "main.jsonl", ("cab/full",))
    main.write_text(main.read_text() + "not json\n")
    with pytest.raises(ScoreFileError, match=r"main\.jsonl:3: not valid JSON"):
        ablations._merge_scores([("main", main, "cab/full")], tmp_path / "m.jsonl")


def test_ablation_e1_scores_each_row_then_evaluates_the_merged_files(tmp_path, monkeypatch):
    p = get_preset("smoke")
    rows = [row for row, _ in p.ablations]
    for split in ("dev", "test"):
        scores(tmp_path / "e1" / f"scores_{split}.jsonl", ("cab/full",), (f"{split}0",))
        for row in rows:
            scores(tmp_path / "ablations" / "e1_parts" / row / f"scores_{split}.jsonl", (f"{row}/full",),
                   (f"{split}0",))
    ran = []
    monkeypatch.setattr(ablations, "run_commands", lambda stage, out, named, parallel: ran.append(named) or {})
    cmds, summary = ablations.stage_ablation_e1(tmp_path, p)
    assert [name for name, _ in ran[0]] == rows and [name for name, _ in ran[1]] == ["e1"]
    assert summary["score_lines"] == {"dev": 1 + len(rows), "test": 1 + len(rows)}
    merged = read_scores(tmp_path / "ablations" / "e1" / "scores_test.jsonl")
    assert [r.method for r in merged] == ["main/full", *(f"{row}/full" for row in rows)]
    e1 = cmds[-1]
    assert e1[e1.index("--dev_scores") + 1] == str(tmp_path / "ablations" / "e1" / "scores_dev.jsonl")
