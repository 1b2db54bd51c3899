"""build_shards on real files: events equal the ground truth, bad recordings are skipped, reruns resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.vpt import RecordingError
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording

LOG = "minecraft.mine_block:minecraft.oak_log"
TABLE = "minecraft.craft_item:minecraft.crafting_table"
ROOT = Path(__file__).parents[1]


def good_recordings(root: Path) -> dict[tuple[str, str], int]:
    """Writes recordings; returns the ground-truth events {(recording, task): t_star}."""
    truth = {}
    for i in range(6):
        name = f"v7/cara-s{i}-20220102-11000{i}"
        t_log, t_table = 40 + 3 * i, 70 + i
        spec = SyntheticSpec(name, num_lines=100 + 5 * i, seed=i,
                             increments={LOG: [t_log, t_log + 5, 90], TABLE: [t_table] if i % 2 else []},
                             start_values={LOG: i}, attack_stuck=i == 0, scroll_hotbar_at=20 + i,
                             extra_frame=i % 3 == 0, gui_lines=(60, 80) if i % 2 else None)
        write_synthetic_recording(root, spec)
        truth[(name, "mine:oak_log")] = t_log
        if i % 2:
            truth[(name, "craft:crafting_table")] = t_table
    return truth


def bad_recordings(root: Path) -> dict[str, str]:
    """One recording per bad-input path; returns {recording: expected words in the reason}."""
    write_synthetic_recording(root, SyntheticSpec("bad/short_video", num_lines=50, increments={LOG: [20]}))
    jsonl = root / "bad/short_video.jsonl"
    jsonl.write_text(jsonl.read_text() + jsonl.read_text())  # twice the lines the video has
    write_synthetic_recording(root, SyntheticSpec("bad/corrupt_video", num_lines=50, increments={LOG: [20]}))
    mp4 = root / "bad/corrupt_video.mp4"
    mp4.write_bytes(mp4.read_bytes()[:2000])
    write_synthetic_recording(root, SyntheticSpec("bad/truncated_jsonl", num_lines=50, increments={LOG: [20]}))
    jsonl = root / "bad/truncated_jsonl.jsonl"
    jsonl.write_text(jsonl.read_text()[:-40])
    write_synthetic_recording(root, SyntheticSpec("bad/no_stats", num_lines=30, increments={LOG: [10]}))
    jsonl = root / "bad/no_stats.jsonl"
    rows = [json.loads(x) for x in jsonl.read_text().splitlines()]
    del rows[7]["stats"]
    jsonl.write_text("".join(json.dumps(r) + "\n" for r in rows))
    write_synthetic_recording(root, SyntheticSpec("bad/no_video", num_lines=30, increments={LOG: [10]}))
    (root / "bad/no_video.mp4").unlink()
    return {"bad/short_video": "short_video.mp4: video has 50 frames", "bad/corrupt_video": "corrupt_video.mp4",
            "bad/truncated_jsonl": "truncated_jsonl.jsonl:50: malformed json",
            "bad/no_stats": "no_stats.jsonl:8: missing field(s) ['stats']",
            "bad/no_video": "no_video.mp4: video missing"}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("recordings")
    truth, bad = good_recordings(root), bad_recordings(root)
    out = tmp_path_factory.mktemp("shards")
    cfg = BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log", "craft:crafting_table"],
                            workers=2, recordings_per_shard=2, crop=CropConfig(pre_event=30, post_buffer=4))
    return root, out, cfg, truth, bad, build_shards(cfg, progress=False)


def test_events_are_exactly_the_ground_truth(built):
    _, _, _, truth, _, manifest = built
    assert {(e["recording"], e["task"]): e["t_star"] for e in manifest["events"]} == truth
    assert manifest["counts"]["events_per_task"] == {"craft:crafting_table": 3, "mine:oak_log": 6}
    assert manifest["counts"]["events_per_group"] == {"craft": 3, "mine": 6}


def test_bad_recordings_are_skipped_with_a_reason_naming_the_file(built):
    _, _, _, _, bad, manifest = built
    reasons = {s["recording"]: s["reason"] for s in manifest["skipped"]}
    assert set(reasons) == set(bad)
    for rec, words in bad.items():
        assert words in reasons[rec], (rec, reasons[rec])


def test_splits_are_by_recording_deterministic_and_disjoint(built, tmp_path):
    root, _, cfg, _, _, manifest = built
    splits = manifest["splits"]
    assert set(splits.values()) <= {"train", "dev", "test"} and len(splits) == 6
    again = build_shards(BuildShardsConfig(**{**cfg.__dict__, "output": str(tmp_path / "again"), "workers": 1}),
                         progress=False)
    assert again["splits"] == splits and again["events"] == manifest["events"]
    index_splits = {}
    for shard in manifest["shards"]:
        for sample in json.loads((Path(cfg.output) / shard["index"]).read_text())["samples"]:
            index_splits.setdefault(sample["meta"]["recording"], set()).add(sample["meta"]["split"])
    assert all(len(v) == 1 and v.pop() == splits[r] for r, v in index_splits.items())


def test_shards_are_plain_webdataset_tars(built):
    _, out, _, _, _, manifest = built
    wds = pytest.importorskip("webdataset")
    keys = set()
    for shard in manifest["shards"]:
        for sample in wds.WebDataset(str(out / shard["name"]), shardshuffle=False):
            assert {"meta.json", "frames.jpgs", "actions.npy"} <= set(sample)
            meta = json.loads(sample["meta.json"])
            assert len(meta["frame_offsets"]) == meta["stop"] - meta["start"] + 1
            keys.add(sample["__key__"])
    assert len(keys) == len(manifest["events"])


def test_rerun_keeps_finished_shards_and_redoes_missing_ones(built):
    _, out, cfg, _, _, manifest = built
    first, second = out / manifest["shards"][0]["name"], out / manifest["shards"][1]["name"]
    stamp = first.stat().st_mtime_ns
    second.unlink()
    (out / ".stale.tmp").write_bytes(b"half written")
    again = build_shards(cfg, progress=False)
    assert first.stat().st_mtime_ns == stamp and second.exists()
    assert again["events"] == manifest["events"]
    assert all(not p.name.endswith(".tar") or not p.name.startswith(".") for p in out.iterdir())


def test_rerun_with_other_settings_is_refused(built):
    _, out, cfg, _, _, _ = built
    with pytest.raises(ValueError, match="build.json"):
        build_shards(BuildShardsConfig(**{**cfg.__dict__, "jpeg_quality": 50}), progress=False)


def test_strict_fails_fast_on_the_first_bad_recording(built, tmp_path):
    root, _, cfg, _, _, _ = built
    with pytest.raises(RecordingError, match="bad/"):
        build_shards(BuildShardsConfig(**{**cfg.__dict__, "output": str(tmp_path / "s"), "strict": True,
                                          "workers": 1}), progress=False)


def test_a_crash_mid_build_leaves_no_final_names_and_resumes(built, tmp_path):
    root, _, cfg, _, _, manifest = built
    out = tmp_path / "crash"
    code = ("import sys, os\n"
            "from prismatic_cab.data.shards import format as f\n"
            "orig = f.ShardWriter.add\n"
            "def add(self, *a):\n"
            "    orig(self, *a)\n"
            "    if len(self.samples) == 2: os._exit(9)\n"
            "f.ShardWriter.add = add\n"
            "from prismatic_cab.conf.data import BuildShardsConfig, CropConfig\n"
            "from prismatic_cab.data.shards.builder import build_shards\n"
            f"build_shards(BuildShardsConfig(input={str(root)!r}, output={str(out)!r}, tasks={cfg.tasks!r}, "
            "recordings_per_shard=2, crop=CropConfig(pre_event=30, post_buffer=4)), progress=False)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 9, proc.stderr
    assert not any(p.suffix == ".tar" and not p.name.startswith(".") for p in out.iterdir())
    assert not (out / "manifest.json").exists()
    again = build_shards(BuildShardsConfig(**{**cfg.__dict__, "output": str(out), "workers": 1}), progress=False)
    assert again["events"] == manifest["events"]


def test_cli_prints_a_summary(built, tmp_path):
    root, _, _, _, _, _ = built
    proc = subprocess.run([sys.executable, str(ROOT / "vla_scripts" / "build_shards.py"), "--input", str(root),
                           "--output", str(tmp_path / "cli"), "--tasks", "[mine:oak_log]"],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["events"] == 6 and summary["skipped"] == 5
    with tarfile.open(tmp_path / "cli" / "shard-000000.tar") as tar:
        assert any(m.name.endswith(".meta.json") for m in tar.getmembers())


def test_pipeline_finds_exactly_the_testbed_ground_truth(tmp_path):
    from prismatic_cab.sim.demo_data import make_demo_recordings

    truth = make_demo_recordings(tmp_path / "rec", ["mine:oak_log", "craft:crafting_table", "smelt:glass"], 2, seed=1)
    manifest = build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "out"),
                                              dev_fraction=0.0, test_fraction=0.0), progress=False)
    found = sorted((e["recording"], e["task"], e["t_star"]) for e in manifest["events"])
    assert found == sorted(tuple(e) for e in truth["events"])
    assert all(ep["success"] for ep in truth["episodes"])
    on_disk = json.loads((tmp_path / "rec" / "ground_truth.json").read_text())
    assert len(on_disk["episodes"]) == 6 and on_disk["events"] == truth["events"]
    # each recording's sidecar names the task it was recorded for, as the builder's "recorded" negatives read it
    from prismatic_cab.data.shards.scan import recorded_task

    assert [recorded_task(tmp_path / "rec", ep["recording"]) for ep in truth["episodes"]] == \
        [task for task in ("mine:oak_log", "craft:crafting_table", "smelt:glass") for _ in range(2)]
