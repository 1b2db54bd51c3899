"""``util/io.read_json_lines``: the one torn-line rule of every JSON-lines file (resumed logs and score files)."""

from __future__ import annotations

import pytest

from prismatic_cab.eval.core.scores_io import ScoreFileError, read_scores
from prismatic_cab.util.io import read_json_lines

A, B = '{"a": 1}\n', '{"b": 2}\n'


def test_a_resumable_file_drops_a_torn_last_line_with_a_warning_and_cuts_it_off(tmp_path, capsys):
    path = tmp_path / "episodes.jsonl"
    path.write_text(A + "\n" + B + '{"c": ')
    got = read_json_lines(path, resumable=True)
    assert [(line.number, line.value) for line in got] == [(1, {"a": 1}), (3, {"b": 2})]   # the blank line skipped
    assert path.read_text() == A + "\n" + B   # the next append starts a fresh line
    assert "warning: " in (err := capsys.readouterr().err) and "episodes.jsonl:4: a torn last line" in err
    path.write_text(A + '{"c": 3}')            # complete JSON but no newline: the append may not have finished
    assert [line.value for line in read_json_lines(path, resumable=True)] == [{"a": 1}]
    assert path.read_text() == A


def test_a_whole_file_reader_parses_an_unterminated_last_line_and_refuses_a_cut_one(tmp_path):
    path = tmp_path / "scores.jsonl"
    path.write_text(A + '{"c": 3}')
    assert [line.value for line in read_json_lines(path, resumable=False)] == [{"a": 1}, {"c": 3}]
    path.write_text(A + '{"c": ')
    with pytest.raises(ValueError, match=r"scores\.jsonl:2: not valid JSON"):
        read_json_lines(path, resumable=False)
    assert path.read_text() == A + '{"c": '   # a reader that does not resume never cuts


@pytest.mark.parametrize("resumable", [True, False])
def test_a_bad_line_before_the_last_is_an_error_naming_file_and_line(tmp_path, resumable):
    path = tmp_path / "log.jsonl"
    path.write_text(A + '{"b": \n' + B)
    with pytest.raises(ValueError, match=r"log\.jsonl:2: not valid JSON .*expected one JSON object per line"):
        read_json_lines(path, resumable=resumable)
    path.write_text(A + '{"x": NaN}\n')
    with pytest.raises(ValueError, match=r"log\.jsonl:2: not valid JSON \(non-finite number NaN\)"):
        read_json_lines(path, resumable=resumable)
    assert path.read_text() == A + '{"x": NaN}\n'


def test_score_files_follow_the_rule(tmp_path):
    path = tmp_path / "scores.jsonl"
    path.write_text('{"method": "a", "episode": "e0", "task": "mine:x", "t_star": null, "scores": [0.0]}\n{"meth')
    with pytest.raises(ScoreFileError, match=r"scores\.jsonl:2: not valid JSON"):
        read_scores(path)
