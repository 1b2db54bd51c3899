"""``build_shards``: recordings -> events -> crop segments -> tar shards + manifest, resumably and in parallel.

Pass 1 scans every recording's jsonl (validation, counters) in parallel; events are resolved
once over all of them (so sessions can be stitched); pass 2 decodes video and writes shards in
parallel, one shard per group of recordings. A shard counts as finished only when its tar and its
index both carry final names, so a rerun keeps finished shards and redoes the rest; the manifest
is rewritten from the shard indexes at the end. With ``crop.negatives_per_recording`` N > 0 (issue 18's
flag) a recording with no event of any built task also yields N whole-recording "no event" segments (t* null),
for N of the built tasks chosen by a hash of (recording, task), or (``crop.negative_tasks`` "recorded") one segment
for the task a rollout was recorded for, read from its ``.episode.json`` sidecar (the manifest counts the eventless
recordings without one, or whose task is not built: ``eventless_without_recorded_task``). Bad recordings are
skipped with a reason naming the file (``--strict`` fails fast instead).

A rerun only resumes what it started: ``build.json`` records the settings *and* the inputs
(every recording's name and file sizes), and a rerun whose settings or recordings differ is
refused naming the first difference, so shards of two inputs are never mixed in one manifest.
``--overwrite true`` deletes this builder's files in the output (shards, indexes, manifest,
build.json) and starts again; an output folder that holds anything else is never touched.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import sys
from collections import Counter
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.conf.data import BuildShardsConfig
from prismatic_cab.data.crops import Crop, event_crop, negative_crop
from prismatic_cab.data.events import Event, resolve_events
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.shards.format import ShardWriter, encode_jpegs
from prismatic_cab.data.shards.scan import (
    EPISODE_SIDECAR,
    find_recordings,
    recorded_task,
    recording_paths,
    scan_recording,
)
from prismatic_cab.data.tasks import get_task, resolve_tasks
from prismatic_cab.data.vpt import RecordingError, decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.util.io import atomic_write_json

MANIFEST_VERSION = 1


def split_of(recording: str, cfg: BuildShardsConfig) -> str:
    """Deterministic dev/test/train assignment by recording name (disjoint by construction)."""
    digest = hashlib.blake2b(f"{cfg.split_seed}:{recording}".encode(), digest_size=8).digest()
    u = int.from_bytes(digest, "big") / 2**64
    return "dev" if u < cfg.dev_fraction else "test" if u < cfg.dev_fraction + cfg.test_fraction else "train"


def build_settings(cfg: BuildShardsConfig) -> dict:
    """Everything that changes shard content; a rerun into the same output must match it."""
    keep = ("tasks", "frame_size", "jpeg_quality", "dev_fraction", "test_fraction", "split_seed", "stitch_sessions",
            "recordings_per_shard")
    return {"version": MANIFEST_VERSION, **{k: getattr(cfg, k) for k in keep}, **preprocessing_of(cfg).to_json(),
            "crop": asdict(cfg.crop),
            "tasks": sorted(t.task_id for t in resolve_tasks(cfg.tasks))}


def preprocessing_of(cfg: BuildShardsConfig) -> FramePreprocessing:
    """The frame preprocessing of a build (its JPEGs are encoded by the builder): what the manifest records and what
    an export of a model trained on it repeats."""
    return FramePreprocessing(cfg.frame_size, cfg.jpeg_quality, cfg.frame_layout, cfg.fovea_source_width)


def input_fingerprint(root: Path, recordings: list[str]) -> dict[str, list]:
    """Recording name -> [jsonl bytes, mp4 bytes (-1 if missing)], plus the sha256 of its ``.episode.json`` sidecar
    where it has one (``crop.negative_tasks recorded`` reads the task from it, and a same-size edit must show):
    what a resumed build must find again."""
    out = {}
    for r in recordings:
        jsonl, mp4 = recording_paths(root, r)
        out[r] = [jsonl.stat().st_size, mp4.stat().st_size if mp4.is_file() else -1]
        sidecar = root / f"{r}{EPISODE_SIDECAR}"
        if sidecar.is_file():
            out[r].append(hashlib.sha256(sidecar.read_bytes()).hexdigest())
    return out


def _first_difference(old: object, new: object, prefix: str) -> str | None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            diff = _first_difference(old.get(key), new.get(key), f"{prefix}.{key}" if prefix else str(key))
            if diff:
                return diff
        return None
    return None if old == new else f"{prefix} is {old!r} in the existing build, {new!r} now"


def _input_difference(old: dict[str, list], new: dict[str, list]) -> str | None:
    removed, added = sorted(set(old) - set(new)), sorted(set(new) - set(old))
    changed = sorted(r for r in set(old) & set(new) if old[r] != new[r])
    if not (removed or added or changed):
        return None
    parts = [f"{len(x)} {what} (e.g. {x[0]!r})" for x, what in ((added, "recordings added"),
                                                               (removed, "recordings missing"),
                                                               (changed, "recordings changed (size or sidecar)")) if x]
    return ", ".join(parts)


def _is_builder_file(name: str) -> bool:
    return name in ("manifest.json", "build.json") or (name.startswith("shard-") and name.endswith((".tar", ".json"))) \
        or (name.startswith(".") and name.endswith(".tmp"))


def prepare_output(out: Path, settings: dict, inputs: dict, root: Path, overwrite: bool) -> None:
    """Refuse an output that is not this build's (other settings, other inputs, foreign files), or clear it."""
    build_path = out / "build.json"
    if overwrite:
        for p in out.iterdir():
            if p.is_file() and _is_builder_file(p.name):
                p.unlink()
    entries = [p.name for p in out.iterdir() if not (p.name.startswith(".") and p.name.endswith(".tmp"))]
    if not build_path.exists():
        if entries and not overwrite:
            raise ValueError(f"{out}: output folder is not empty and has no build.json (not a build_shards output: "
                             f"{sorted(entries)[:3]}); use an empty --output")
        atomic_write_json(build_path, {"settings": settings, "input": str(root.resolve()), "recordings": inputs})
        return
    try:
        previous = json.loads(build_path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{build_path}: unreadable ({err}); rebuild with --overwrite true") from None
    if not isinstance(previous, dict) or "settings" not in previous or "recordings" not in previous:
        raise ValueError(f"{build_path}: written by an older builder (no input record); rebuild with --overwrite true")
    diff = _first_difference(previous["settings"], settings, "")
    if diff:
        raise ValueError(f"{build_path}: output was built with other settings: {diff}; "
                         f"use a new --output or --overwrite true")
    diff = _input_difference(previous["recordings"], inputs)
    if diff:
        raise ValueError(f"{build_path}: output was built from other recordings ({previous.get('input')}; now "
                         f"{root.resolve()}): {diff}; use a new --output or --overwrite true")


def _scan_job(args):
    root, recording, task_ids, strict = args
    try:
        return scan_recording(Path(root), recording, [get_task(t) for t in task_ids]), None
    except RecordingError as err:
        if strict:
            raise
        return None, {"recording": recording, "reason": str(err)}


def _write_job(args):
    root, out, shard_name, jobs, cfg_dict, strict = args
    cfg = _config_from_dict(cfg_dict)
    writer = ShardWriter(Path(out) / shard_name)
    skipped, tokenizer = [], ActionTokenizer()
    try:
        for recording, split, events, negatives in jobs:
            try:
                samples = _recording_samples(Path(root), recording, split, [Event(**e) for e in events], negatives,
                                             cfg, tokenizer)
                for sample in samples:  # only once the whole recording decoded cleanly
                    writer.add(*sample)
            except RecordingError as err:
                if strict:
                    raise
                skipped.append({"recording": recording, "reason": str(err)})
        writer.close({"skipped": skipped})
    except BaseException:
        writer.abort()
        raise
    return shard_name


def negative_tasks(recordings: list[str], with_events: set[str], task_ids: list[str], per_recording: int,
                   recorded: dict[str, str | None] | None = None) -> dict[str, list[str]]:
    """Recording -> the tasks of its "no event" segments: for each recording without any event, the first
    ``per_recording`` built tasks in the order of a hash of (recording, task) (deterministic, no RNG state); with
    ``recorded`` (recording -> the task it was recorded for, ``crop.negative_tasks`` "recorded"), that task alone,
    for the recordings whose task is a built one."""
    if per_recording == 0:
        return {}
    if recorded is not None:
        return {r: [recorded[r]] for r in recordings if r not in with_events and recorded[r] in task_ids}
    def rank(recording: str, task: str) -> bytes:
        return hashlib.blake2b(f"{recording}|{task}".encode(), digest_size=8).digest()
    return {r: sorted(task_ids, key=lambda t: rank(r, t))[:per_recording] for r in recordings if r not in with_events}


def _recording_samples(root: Path, recording: str, split: str, events: list[Event], negatives: list[str],
                       cfg: BuildShardsConfig, tokenizer: ActionTokenizer) -> list[tuple[str, dict, bytes, np.ndarray]]:
    jsonl_path, mp4_path = recording_paths(root, recording)
    lines = read_jsonl(jsonl_path)
    actions = jsonl_to_actions(lines, jsonl_path)
    buttons, mice = tokenizer.encode_batch(actions.keys, actions.camera)
    crops: list[tuple[str, int | None, Crop | None]] = [(e.task, e.t_star, event_crop(e.t_star, len(lines), cfg.crop))
                                                        for e in events]
    crops += [(task, None, negative_crop(len(lines))) for task in negatives]
    crops = [(task, t_star, c) for task, t_star, c in crops if c is not None]
    if not crops:
        return []
    samples = []
    frames = decode_frames(mp4_path, preprocessing_of(cfg), limit=max(c.stop for _, _, c in crops),
                           gui_open=actions.gui_open, cursor_xy=actions.cursor_xy)
    for task, t_star, crop in crops:
        if len(frames) < crop.stop:
            raise RecordingError(mp4_path, f"video ended at frame {len(frames)}, segment needs {crop.stop}")
        blob, offsets = encode_jpegs(frames[crop.start:crop.stop], cfg.jpeg_quality)
        table = np.stack([buttons[crop.start:crop.stop], mice[crop.start:crop.stop],
                          actions.is_null[crop.start:crop.stop].astype(np.int64)], 1)
        key_t = "none" if t_star is None else t_star
        key = hashlib.blake2b(f"{recording}|{task}|{key_t}".encode(), digest_size=10).hexdigest()
        meta = {"recording": recording, "task": task, "group": get_task(task).group,
                "t_star": t_star, "start": crop.start, "stop": crop.stop, "decision_lo": crop.decision_lo,
                "decision_hi": crop.decision_hi, "split": split, "frame_offsets": offsets,
                "null_decisions": [int(t) for t in range(crop.decision_lo, crop.decision_hi + 1) if actions.is_null[t]]}
        samples.append((key, meta, blob, table))
    return samples


def _config_from_dict(d: dict) -> BuildShardsConfig:
    from prismatic_cab.conf.data import CropConfig

    return BuildShardsConfig(**{**d, "crop": CropConfig(**d["crop"])})


def _pool(workers: int):
    return mp.get_context("spawn").Pool(workers) if workers > 1 else None


def _imap(pool, fn, jobs):
    return pool.imap(fn, jobs) if pool is not None else map(fn, jobs)


def build_shards(cfg: BuildShardsConfig, progress: bool | None = None) -> dict:
    """Build (or resume building) ``cfg.output``; returns the manifest."""
    root, out = Path(cfg.input), Path(cfg.output)
    progress = sys.stderr.isatty() if progress is None else progress
    tasks = resolve_tasks(cfg.tasks)
    settings = build_settings(cfg)
    recordings = find_recordings(root)
    out.mkdir(parents=True, exist_ok=True)
    prepare_output(out, settings, input_fingerprint(root, recordings), root, cfg.overwrite)

    pool = _pool(cfg.workers)
    try:
        jobs = [(str(root), r, [t.task_id for t in tasks], cfg.strict) for r in recordings]
        scans, skipped = [], []
        for scan, skip in tqdm(_imap(pool, _scan_job, jobs), total=len(jobs), desc="scan", disable=not progress):
            (scans.append(scan) if scan is not None else skipped.append(skip))
        events = resolve_events({s.recording: s.tracks for s in scans}, stitch=cfg.stitch_sessions)
        by_recording: dict[str, list[dict]] = {}
        for e in events:
            by_recording.setdefault(e.recording, []).append(asdict(e))
        splits = {s.recording: split_of(s.recording, cfg) for s in scans}
        recorded = {s.recording: recorded_task(root, s.recording) for s in scans} \
            if cfg.crop.negative_tasks == "recorded" else None   # CropConfig: "recorded" means N = 1
        negatives = negative_tasks([s.recording for s in scans], set(by_recording), [t.task_id for t in tasks],
                                   cfg.crop.negatives_per_recording, recorded)
        with_segments = sorted(set(by_recording) | set(negatives))
        groups = [with_segments[i:i + cfg.recordings_per_shard] for i in range(0, len(with_segments),
                                                                               cfg.recordings_per_shard)]
        cfg_dict = {**asdict(cfg), "crop": asdict(cfg.crop)}
        pending = []
        for i, group in enumerate(groups):
            name = f"shard-{i:06d}.tar"
            if not ((out / name).exists() and (out / name).with_suffix(".index.json").exists()):
                jobs = [(r, splits[r], by_recording.get(r, []), negatives.get(r, [])) for r in group]
                pending.append((str(root), str(out), name, jobs, cfg_dict, cfg.strict))
        for _ in tqdm(_imap(pool, _write_job, pending), total=len(pending), desc="shards", disable=not progress):
            pass
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    manifest = _manifest(out, [f"shard-{i:06d}.tar" for i in range(len(groups))], skipped, splits, settings)
    if recorded is not None:   # eventless recordings that gave no negative: no sidecar, or a task not built
        manifest["counts"]["eventless_without_recorded_task"] = sum(
            1 for s in scans if s.recording not in by_recording and s.recording not in negatives)
    atomic_write_json(out / "manifest.json", manifest)
    return manifest


def _manifest(out: Path, shard_names: list[str], skipped: list[dict], splits: dict[str, str], settings: dict) -> dict:
    events, shards, per_task, per_group, per_split, no_event = [], [], Counter(), Counter(), Counter(), Counter()
    skipped = list(skipped)
    for name in shard_names:
        index = json.loads((out / name).with_suffix(".index.json").read_text())
        skipped += index["skipped"]
        shards.append({"name": name, "index": Path(name).with_suffix(".index.json").name,
                       "segments": len(index["samples"])})
        for sample in index["samples"]:
            m = sample["meta"]
            per_split[m["split"]] += 1
            if m["t_star"] is None:
                no_event[m["task"]] += 1
                continue
            events.append({"recording": m["recording"], "task": m["task"], "t_star": m["t_star"]})
            per_task[m["task"]] += 1
            per_group[m["group"]] += 1
    bad = {s["recording"] for s in skipped}
    return {
        "version": MANIFEST_VERSION,
        "build": settings,
        "events": sorted(events, key=lambda e: (e["recording"], e["task"])),
        "skipped": sorted(skipped, key=lambda s: s["recording"]),
        "splits": {r: s for r, s in sorted(splits.items()) if r not in bad},
        "counts": {"events_per_task": dict(sorted(per_task.items())),
                   "events_per_group": dict(sorted(per_group.items())),
                   "segments_per_split": dict(sorted(per_split.items())),
                   "no_event_segments_per_task": dict(sorted(no_event.items())),
                   "recordings": len(splits) - len(bad & set(splits)),
                   "skipped": len(skipped)},
        "shards": shards,
    }
