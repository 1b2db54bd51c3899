"""E1 rollout banks: VPT-format recordings of fixed trajectories plus ``bank.json``, and reading them back.

A bank is a folder of recordings (``<recording>.mp4`` + ``.jsonl``, as ``ground_truth.json`` names
them: relative paths without suffix) and ``bank.json`` = ``{"split", "episodes": [...]}`` with, per
episode, ``recording``, ``task``, ``instruction``, ``seed``, ``behaviour``, ``t_star`` (the first
success, or null) and ``length`` (steps). Nothing else is assumed, so a folder of real VPT
recordings with a hand-written (or ``index_recordings``-written) ``bank.json`` is a bank too.
Reading an episode gives its frames through the export's preprocessing (the same function the
shards were built with) and its action tokens through the same tokenizer training used.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.data.preprocess import FramePreprocessing, jpeg_roundtrip
from prismatic_cab.data.tasks import get_task
from prismatic_cab.data.vpt import decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.eval.metrics import task_group

BANK_FILE = "bank.json"
EPISODE_FIELDS = ("recording", "task", "instruction", "seed", "behaviour", "t_star", "length")  # bank.json, per episode


class BankError(ValueError):
    pass


@dataclass(frozen=True)
class BankEpisode:
    recording: str
    task: str
    instruction: str
    seed: int | None
    behaviour: str
    t_star: int | None
    length: int

    @property
    def group(self) -> str:
        return task_group(self.task)


@dataclass(frozen=True)
class Bank:
    root: Path
    split: str
    episodes: tuple[BankEpisode, ...]

    @classmethod
    def load(cls, root: str | Path) -> Bank:
        root = Path(root)
        path = root / BANK_FILE
        if not path.is_file():
            raise BankError(f"{root}: not a bank (no {BANK_FILE}; build one with vla_scripts/build_bank.py)")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise BankError(f"{path}: not valid JSON ({err})") from None
        if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
            raise BankError(f"{path}: expected an object with an 'episodes' list")
        episodes, seen = [], set()
        for i, e in enumerate(data["episodes"]):
            where = f"{path}: episodes[{i}]"
            missing = [k for k in ("recording", "task", "instruction", "t_star", "length") if k not in e]
            if missing:
                raise BankError(f"{where}: missing field(s) {missing}")
            try:
                get_task(e["task"])
            except ValueError as err:  # unknown task ids: name the file and the field, and the registry
                raise BankError(f"{where}: field 'task': {err}") from None
            length = e["length"]
            if not isinstance(length, int) or length < 1:
                raise BankError(f"{where}: length must be an integer >= 1, got {length!r}")
            t_star = e["t_star"]
            if t_star is not None and not (isinstance(t_star, int) and 0 <= t_star < length):
                raise BankError(f"{where}: t_star must be null or an integer in [0, {length}), got {t_star!r}")
            if e["recording"] in seen:
                raise BankError(f"{where}: recording {e['recording']!r} listed twice")
            seen.add(e["recording"])
            episodes.append(BankEpisode(e["recording"], e["task"], e["instruction"], e.get("seed"),
                                        e.get("behaviour", "unknown"), t_star, length))
        return cls(root, str(data.get("split", "unknown")), tuple(episodes))

    def paths(self, episode: BankEpisode) -> tuple[Path, Path]:
        return self.root / f"{episode.recording}.mp4", self.root / f"{episode.recording}.jsonl"

    def event_rates(self) -> dict[str, dict]:
        """Per task and per group: episodes, event episodes, and the event rate."""
        out: dict[str, dict] = {}
        for key_of in (lambda e: e.task, lambda e: e.group):
            for e in self.episodes:
                row = out.setdefault(key_of(e), {"episodes": 0, "events": 0})
                row["episodes"] += 1
                row["events"] += e.t_star is not None
        for row in out.values():
            row["event_rate"] = row["events"] / row["episodes"]
        return out


@dataclass
class EpisodeData:
    """One bank episode ready for a policy: preprocessed frames and action tokens, one per step."""

    episode: BankEpisode
    frames: np.ndarray      # uint8 (T, S, S, 3) after the export's preprocessing
    button_ids: np.ndarray  # int64 (T,)
    mouse_ids: np.ndarray   # int64 (T,)


def read_episode(bank: Bank, episode: BankEpisode, prep: FramePreprocessing,
                 tokenizer: ActionTokenizer) -> EpisodeData:
    """Frames and actions of ``episode``, through exactly the shard builder's decode + the dataset's JPEG path."""
    mp4, jsonl = bank.paths(episode)
    lines = read_jsonl(jsonl)
    if len(lines) < episode.length:
        raise BankError(f"{jsonl}: {len(lines)} lines, bank.json says length {episode.length}")
    actions = jsonl_to_actions(lines[: episode.length], jsonl)
    frames = decode_frames(mp4, prep.frame_size, limit=episode.length, gui_open=actions.gui_open,
                           cursor_xy=actions.cursor_xy)
    if len(frames) < episode.length:
        raise BankError(f"{mp4}: {len(frames)} frames, bank.json says length {episode.length}")
    if prep.jpeg_quality is not None:
        frames = np.stack([jpeg_roundtrip(f, int(prep.jpeg_quality)) for f in frames])
    buttons, mice = tokenizer.encode_batch(actions.keys, actions.camera)
    return EpisodeData(episode, frames, buttons.astype(np.int64), mice.astype(np.int64))
