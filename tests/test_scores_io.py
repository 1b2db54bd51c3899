"""``scores_io``: score files round-trip, and every bad line is one error naming file:line."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.eval.core.scores_io import (
    ScoreFileError,
    ScoreRecord,
    append_scores,
    group_by_method,
    read_scores,
    write_scores,
)


def rec(method, episode, task="mine:oak_log", t_star=3, scores=(0.0, 1.0, 2.0, 3.0, 4.0)):
    return ScoreRecord(method, episode, task, t_star, np.asarray(scores, dtype=float))


def test_score_file_roundtrip_and_append(tmp_path):
    path = write_scores(tmp_path / "s.jsonl", [rec("a", "e0"), rec("b", "e0", t_star=None)])
    append_scores(path, [rec("a", "e1", "craft:stick", 0)])
    got = read_scores(path)
    assert [(r.method, r.episode, r.t_star) for r in got] == [("a", "e0", 3), ("b", "e0", None), ("a", "e1", 0)]
    np.testing.assert_array_equal(got[0].scores, [0, 1, 2, 3, 4])
    assert list(group_by_method(got)) == ["a", "b"] and len(group_by_method(got)["a"]) == 2


GOOD = '{"method": "a", "episode": "e0", "task": "mine:oak_log", "t_star": 1, "scores": [0.0, 1.0]}'


@pytest.mark.parametrize("bad, expect", [
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, 1.0', "not valid JSON"),
    ('{"method": "a", "task": "mine:x", "t_star": 1, "scores": [0.0]}', r"missing field\(s\) \['episode'\]"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, NaN]}', "not valid JSON"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, 1e999]}', r"'scores'\[1\]"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 2, "scores": [0.0, 1.0]}',
     r"'t_star' is 2; expected a step in \[0, 2\)"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": -1, "scores": [0.0, 1.0]}', "'t_star' is -1"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1.5, "scores": [0.0, 1.0]}', "integer step"),
    ('{"method": "a", "episode": "e1", "task": "oak_log", "t_star": null, "scores": [0.0]}', "group:target"),
    ('{"method": "a", "episode": "e1", "task": "mining:x", "t_star": null, "scores": [0.0]}', "group in"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": null, "scores": []}', "non-empty list"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": null, "scores": [true]}', r"'scores'\[0\]"),
    (GOOD, r"duplicate \(method, episode\) = \('a', 'e0'\), first given on line 1"),
    ('[1, 2]', "expected a JSON object"),
])
def test_score_file_errors_name_file_and_line(tmp_path, bad, expect):
    path = tmp_path / "scores.jsonl"
    path.write_text(GOOD + "\n\n" + bad + "\n")
    with pytest.raises(ScoreFileError, match=rf"scores\.jsonl:3: .*{expect}"):
        read_scores(path)
