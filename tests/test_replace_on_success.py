"""``util/replace_on_success``: an overwriting run keeps the old results until it succeeds, and gives them back
whole (files, folders, links) when it fails."""

from pathlib import Path

import pytest

from prismatic_cab.util.replace_on_success import replaced_on_success

NAMES = ("results.json", "videos", "link.json")


def old_results(folder: Path) -> None:
    (folder / "results.json").write_text("old")
    (folder / "videos").mkdir()
    (folder / "videos" / "a.mp4").write_text("old video")
    (folder / "link.json").symlink_to("results.json")
    (folder / "keep.txt").write_text("not ours")


def test_a_failed_run_gives_the_old_results_back_and_drops_its_own(tmp_path):
    old_results(tmp_path)
    with pytest.raises(RuntimeError, match="refused"):
        with replaced_on_success(tmp_path, NAMES, ".aside", enabled=True):
            assert not (tmp_path / "results.json").exists() and not (tmp_path / "videos").exists()
            (tmp_path / "results.json").write_text("half-written")
            (tmp_path / "videos").mkdir()
            (tmp_path / "videos" / "b.mp4").write_text("new video")   # a non-empty folder: removed, not renamed over
            (tmp_path / "other").mkdir()
            (tmp_path / "link.json").symlink_to("other")   # a link to a folder: unlinked, its target left alone
            raise RuntimeError("refused")
    assert (tmp_path / "results.json").read_text() == "old"
    assert (tmp_path / "videos" / "a.mp4").read_text() == "old video" and not (tmp_path / "videos" / "b.mp4").exists()
    assert (tmp_path / "link.json").is_symlink() and (tmp_path / "link.json").read_text() == "old"
    assert (tmp_path / "keep.txt").read_text() == "not ours" and not (tmp_path / ".aside").exists()
    assert (tmp_path / "other").is_dir()


def test_a_run_that_succeeds_leaves_only_its_own_results(tmp_path):
    old_results(tmp_path)
    (tmp_path / ".aside").mkdir()   # the leftovers of an overwrite that was killed
    (tmp_path / ".aside" / "stale").write_text("x")
    with replaced_on_success(tmp_path, NAMES, ".aside", enabled=True):
        assert not (tmp_path / ".aside" / "stale").exists()
        (tmp_path / "results.json").write_text("new")
    assert (tmp_path / "results.json").read_text() == "new" and not (tmp_path / "videos").exists()
    assert not (tmp_path / ".aside").exists() and (tmp_path / "keep.txt").exists()


def test_without_overwrite_nothing_is_moved(tmp_path):
    old_results(tmp_path)
    with pytest.raises(RuntimeError):
        with replaced_on_success(tmp_path, NAMES, ".aside", enabled=False):
            assert (tmp_path / "results.json").read_text() == "old"
            raise RuntimeError("fails")
    assert (tmp_path / "results.json").read_text() == "old" and not (tmp_path / ".aside").exists()
