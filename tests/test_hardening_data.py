"""Hardening of the data path: bad values in recordings are refused at read time, a resumed shard build
only continues the build it started, and a ``--strict`` failure crosses the worker pool intact."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.vpt import RecordingError, jsonl_to_actions, read_jsonl
from prismatic_cab.data.vpt.jsonl import stat_series
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording

LOG = "minecraft.mine_block:minecraft.oak_log"
ROOT = Path(__file__).parents[1]


def recordings(root: Path, names=("a", "b"), num_lines=40) -> Path:
    for i, name in enumerate(names):
        write_synthetic_recording(root, SyntheticSpec(f"v7/{name}", num_lines=num_lines, seed=i,
                                                      increments={LOG: [20]}))
    return root


def edit_line(jsonl: Path, line: int, edit) -> None:
    """Replace jsonl line ``line`` (0-based) by ``edit(text)``; raw text, so NaN/Infinity stay as json writes them."""
    rows = jsonl.read_text().splitlines()
    rows[line] = edit(rows[line])
    jsonl.write_text("\n".join(rows) + "\n")


def config(root, out, **kw) -> BuildShardsConfig:
    return BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0.0,
                             test_fraction=0.0, crop=CropConfig(pre_event=10, post_buffer=2), **kw)


@pytest.mark.parametrize("field, bad", [("dx", "NaN"), ("dy", "Infinity"), ("dx", "-Infinity"), ("x", "NaN"),
                                        ("dx", '"12"'), ("dy", "true")])
def test_non_finite_or_non_numeric_mouse_values_are_refused_naming_file_and_line(tmp_path, field, bad):
    recordings(tmp_path, names=("a",))
    jsonl = tmp_path / "v7/a.jsonl"
    edit_line(jsonl, 6, lambda t: t.replace(f'"{field}":', f'"{field}":{bad},"_was":', 1))
    lines = read_jsonl(jsonl)
    with pytest.raises(RecordingError, match=rf"a\.jsonl:7: mouse\.{field} must be a finite number"):
        jsonl_to_actions(lines, jsonl)


def test_bad_counters_and_hotbar_are_refused(tmp_path):
    recordings(tmp_path, names=("a",))
    jsonl = tmp_path / "v7/a.jsonl"
    edit_line(jsonl, 30, lambda t: t.replace(f'"{LOG}":1', f'"{LOG}":NaN'))
    with pytest.raises(RecordingError, match=r"a\.jsonl:31: stats\['minecraft.mine_block:minecraft.oak_log'\]"):
        stat_series(read_jsonl(jsonl), LOG, jsonl)
    edit_line(jsonl, 30, lambda t: t.replace(f'"{LOG}":NaN', f'"{LOG}":-1'))
    with pytest.raises(RecordingError, match="non-negative integer"):
        stat_series(read_jsonl(jsonl), LOG, jsonl)
    edit_line(jsonl, 3, lambda t: t.replace('"hotbar":0', '"hotbar":1.5'))
    with pytest.raises(RecordingError, match=r"a\.jsonl:4: hotbar must be an integer 0\.\.8"):
        jsonl_to_actions(read_jsonl(jsonl), jsonl)


def test_finite_huge_camera_motion_is_clamped_to_the_outermost_bin(tmp_path):
    from prismatic_cab.actions.tokenizer import ActionTokenizer

    recordings(tmp_path, names=("a",))
    jsonl = tmp_path / "v7/a.jsonl"
    edit_line(jsonl, 5, lambda t: t.replace('"dx":', '"dx":1e300,"_was":', 1))
    actions = jsonl_to_actions(read_jsonl(jsonl), jsonl)
    tok = ActionTokenizer()
    _, mouse = tok.encode_batch(actions.keys, actions.camera)
    assert 0 <= mouse.min() and mouse.max() < tok.num_mouse
    assert mouse[5] % tok.camera.bins_per_axis == tok.camera.bins_per_axis - 1  # yaw: outermost bin


@pytest.mark.parametrize("workers", [1, 2])
def test_a_nan_camera_recording_is_skipped_or_fails_under_strict(tmp_path, workers):
    root = recordings(tmp_path / "rec", names=("a", "b", "c"))
    edit_line(root / "v7/b.jsonl", 12, lambda t: t.replace('"dx":', '"dx":NaN,"_was":', 1))
    manifest = build_shards(config(root, tmp_path / "out", workers=workers), progress=False)
    assert [s["recording"] for s in manifest["skipped"]] == ["v7/b"]
    assert "b.jsonl:13: mouse.dx must be a finite number" in manifest["skipped"][0]["reason"]
    assert {e["recording"] for e in manifest["events"]} == {"v7/a", "v7/c"}
    with pytest.raises(RecordingError, match=r"b\.jsonl:13: mouse\.dx"):
        build_shards(config(root, tmp_path / "strict", workers=workers, strict=True), progress=False)


def test_a_resumed_build_with_other_inputs_is_refused_or_rebuilt_with_overwrite(tmp_path):
    first = recordings(tmp_path / "first", names=("a", "b"))
    other = recordings(tmp_path / "other", names=("c", "d"))
    out = tmp_path / "out"
    build_shards(config(first, out), progress=False)
    with pytest.raises(ValueError, match=r"build\.json: output was built from other recordings.*2 recordings added"):
        build_shards(config(other, out), progress=False)
    with pytest.raises(ValueError, match=r"build\.json: output was built with other settings: crop\.pre_event is 10"):
        other_crop = CropConfig(pre_event=12, post_buffer=2)
        build_shards(BuildShardsConfig(**{**config(first, out).__dict__, "crop": other_crop}), progress=False)
    edit_line(first / "v7/a.jsonl", 2, lambda t: t + " ")  # same name, other content
    with pytest.raises(ValueError, match="1 recordings changed \\(size or sidecar\\)"):
        build_shards(config(first, out), progress=False)
    rebuilt = build_shards(config(other, out, overwrite=True), progress=False)
    assert {e["recording"] for e in rebuilt["events"]} == {"v7/c", "v7/d"}
    assert set(rebuilt["splits"]) == {"v7/c", "v7/d"}
    assert build_shards(config(other, out), progress=False)["events"] == rebuilt["events"]  # a true resume


def test_a_foreign_output_folder_is_refused(tmp_path):
    root = recordings(tmp_path / "rec", names=("a",))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty and has no build.json"):
        build_shards(config(root, tmp_path / "out"), progress=False)
    build_shards(config(root, tmp_path / "out", overwrite=True), progress=False)  # overwrite leaves others' files
    assert (tmp_path / "out" / "notes.txt").read_text() == "mine"


def test_cli_refusal_is_one_line(tmp_path):
    first = recordings(tmp_path / "first", names=("a",))
    other = recordings(tmp_path / "other", names=("c",))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    script = str(ROOT / "vla_scripts" / "build_shards.py")
    for root, code in ((first, 0), (other, 2)):
        proc = subprocess.run([sys.executable, script, "--input", str(root), "--output", str(tmp_path / "out"),
                               "--tasks", "[mine:oak_log]"], capture_output=True, text=True, env=env)
        assert proc.returncode == code, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "other recordings" in lines[0]
    summary = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert {e["recording"] for e in summary["events"]} == {"v7/a"}
