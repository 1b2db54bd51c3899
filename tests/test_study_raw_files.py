"""``study/raw_files``: the score files the report links are packed deterministically, and a missing one is named."""

from __future__ import annotations

import gzip
from types import SimpleNamespace

import pytest

from prismatic_cab.study.raw_files import RAW_FILES, pack_scores, raw_files_section


def study_folder(tmp_path):
    for name in RAW_FILES:
        path = tmp_path / name.removesuffix(".gz")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f'{{"file": "{name}"}}\n')
    return tmp_path


def test_packed_scores_are_the_plain_files_and_the_same_bytes_on_every_rerun(tmp_path):
    out = study_folder(tmp_path)
    first = [p.read_bytes() for p in pack_scores(out)]
    again = [p.read_bytes() for p in pack_scores(out)]
    assert first == again and all(data[4:8] == bytes(4) for data in first)   # no time in the gzip header
    for split, data in zip(("dev", "test"), first):
        assert gzip.decompress(data) == (out / "e1" / f"scores_{split}.jsonl").read_bytes()


def test_the_section_links_every_raw_file_and_names_a_missing_one(tmp_path):
    out = study_folder(tmp_path)
    e1 = SimpleNamespace(n_bootstrap=123, seed=4, calibrated_by="oneshot_f1")
    text = "\n".join(raw_files_section(out, e1))
    assert all(f"]({name})" in text for name in RAW_FILES)
    assert "--calibrate_by oneshot_f1 --bootstrap 123 --seed 4" in text
    (out / "e2" / "episodes.jsonl").unlink()
    with pytest.raises(FileNotFoundError, match="raw result files missing: e2/episodes.jsonl"):
        raw_files_section(out, e1)
    (out / "e1" / "scores_dev.jsonl").unlink()
    with pytest.raises(FileNotFoundError, match="scores_dev.jsonl: the E1 stage's dev score file is missing"):
        pack_scores(out)
