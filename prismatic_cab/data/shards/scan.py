"""Pass 1 of the shard build: read one recording's jsonl (and the mp4's frame count) and check it.

Cheap (no video decoding), so all recordings are scanned before events are resolved across the
segments of a session. A recording that cannot be used raises ``RecordingError`` naming the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.data.events import CounterTrack
from prismatic_cab.data.tasks import Task
from prismatic_cab.data.vpt import RecordingError, count_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.data.vpt.jsonl import stat_series


@dataclass
class RecordingScan:
    recording: str
    num_lines: int
    num_frames: int
    tracks: dict[str, CounterTrack]   # task id -> its success counter


def recording_paths(root: Path, recording: str) -> tuple[Path, Path]:
    return root / f"{recording}.jsonl", root / f"{recording}.mp4"


#: a recorded rollout's record beside its recording (``eval.closed_loop.recorded`` writes it: the task the episode
#: was rolled out for, its seed and t*); ``<recording><EPISODE_SIDECAR>``
EPISODE_SIDECAR = ".episode.json"


def recorded_task(root: Path, recording: str) -> str | None:
    """The task a rollout was recorded for (its sidecar's ``task``), or None for a recording without a sidecar."""
    path = root / f"{recording}{EPISODE_SIDECAR}"
    if not path.is_file():
        return None
    try:
        task = json.loads(path.read_text()).get("task")
    except (json.JSONDecodeError, AttributeError):
        raise RecordingError(path, "expected a JSON object with a 'task' field") from None
    if not isinstance(task, str):
        raise RecordingError(path, f"field 'task': expected a task id string, got {task!r}")
    return task


def find_recordings(root: Path) -> list[str]:
    """Recording names (relative path without suffix) of every ``*.jsonl`` under ``root``, sorted."""
    if not root.is_dir():
        raise FileNotFoundError(f"input folder not found: {root}")
    return sorted(str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.jsonl") if not p.name.startswith("."))


def scan_recording(root: Path, recording: str, tasks: list[Task]) -> RecordingScan:
    jsonl_path, mp4_path = recording_paths(root, recording)
    lines = read_jsonl(jsonl_path)
    jsonl_to_actions(lines, jsonl_path)  # validates every action field
    if not mp4_path.is_file():
        raise RecordingError(mp4_path, "video missing")
    num_frames = count_frames(mp4_path)
    if not len(lines) <= num_frames <= len(lines) + 1:
        raise RecordingError(mp4_path, f"video has {num_frames} frames but {jsonl_path.name} has {len(lines)} lines "
                                       f"(expected n_json <= n_mp4 <= n_json + 1)")
    tracks = {t.task_id: CounterTrack.from_series(stat_series(lines, t.stat_key, jsonl_path)) for t in tasks}
    return RecordingScan(recording, len(lines), num_frames, tracks)
