"""E1 rollout banks: VPT-format recordings of fixed trajectories plus ``bank.json``, and reading them back.

A bank is a folder of recordings (``<recording>.mp4`` + ``.jsonl``, as ``ground_truth.json`` names
them: relative paths without suffix) and ``bank.json`` = ``{"split", "episodes": [...]}`` with, per
episode, ``recording``, ``task``, ``instruction``, ``seed``, ``behaviour``, ``t_star`` (the first
success, or null) and ``length`` (steps). Nothing else is assumed, so a folder of real VPT
recordings with a hand-written (or ``index_recordings``-written) ``bank.json`` is a bank too.
Reading an episode gives its frames through the export's preprocessing (the same function the
shards were built with) and its action tokens through the same tokenizer training used.

**Sealed banks.** Why: copying one episode's mp4 over another's of the same length, or editing
``t_star``/``task`` in ``bank.json``, changed E1 silently. A bank written by this stack (the bank
builder, ``index_recordings``, ``build_bank.py --seal true`` for a hand-written ``bank.json``)
records per episode ``files = {"mp4": {"size", "sha256"}, "jsonl": {...}}`` and, top-level,
``episodes_sha256`` = the sha256 of the episode list (``episodes_digest``: canonical JSON). Loading
checks the list against its digest (an edited field is refused; a deliberate edit is resealed with
``--seal true``) and the sizes of the files; reading an episode checks both files' size and sha256
before decoding them, refusing a swapped or edited file by name. The seal guards against mistakes,
not against someone who recomputes it. A ``bank.json`` without ``episodes_sha256`` (hand-written)
loads, but its episodes cannot be read until it is sealed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.data.preprocess import FramePreprocessing, jpeg_roundtrip
from prismatic_cab.data.tasks import get_task
from prismatic_cab.data.vpt import decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.eval.core.metrics import task_group

BANK_FILE = "bank.json"
EPISODE_FIELDS = ("recording", "task", "instruction", "seed", "behaviour", "t_star", "length")  # bank.json, per episode
SEAL_FIELD = "episodes_sha256"           # bank.json, top level: the digest of the episode list
RECORDING_SUFFIXES = ("mp4", "jsonl")    # the files of an episode, each sealed by size and sha256


class BankError(ValueError):
    pass


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def episodes_digest(episodes: list) -> str:
    """The seal of ``bank.json``'s episode list: sha256 of its canonical JSON (sorted keys, no spaces)."""
    return hashlib.sha256(json.dumps(episodes, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def recording_files(root: Path, recording: str) -> dict:
    """``files`` of one episode: size and sha256 of its mp4 and jsonl (they must exist)."""
    out = {}
    for suffix in RECORDING_SUFFIXES:
        path = root / f"{recording}.{suffix}"
        if not path.is_file():
            raise BankError(f"{path}: missing (the recording of a bank episode)")
        out[suffix] = {"size": path.stat().st_size, "sha256": sha256_of(path)}
    return out


def sealed_bank_json(root: Path, split: str, episodes: list[dict], **extra) -> dict:
    """The body of a sealed ``bank.json``: every episode with its ``files``, and the list's digest."""
    episodes = [{**e, "files": recording_files(root, e["recording"])} for e in episodes]
    return {"split": split, **extra, "episodes": episodes, SEAL_FIELD: episodes_digest(episodes)}


@dataclass(frozen=True)
class BankEpisode:
    recording: str
    task: str
    instruction: str
    seed: int | None
    behaviour: str
    t_star: int | None
    length: int
    #: sealed banks: ((suffix, size, sha256), ...) of the mp4 and jsonl; None for an unsealed bank.json
    files: tuple[tuple[str, int, str], ...] | None = None

    @property
    def group(self) -> str:
        return task_group(self.task)


def read_bank_json(root: str | Path) -> object:
    """The parsed ``bank.json`` of ``root`` (one line naming the folder or file if it is missing or not JSON)."""
    root = Path(root)
    path = root / BANK_FILE
    if not path.is_file():
        raise BankError(f"{root}: not a bank (no {BANK_FILE}; build one with vla_scripts/build_bank.py)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise BankError(f"{path}: not valid JSON ({err})") from None


@dataclass(frozen=True)
class Bank:
    root: Path
    split: str
    episodes: tuple[BankEpisode, ...]

    @classmethod
    def load(cls, root: str | Path) -> Bank:
        return cls.from_json(Path(root), read_bank_json(root))

    @classmethod
    def from_json(cls, root: Path, data: object) -> Bank:
        """The bank of ``root`` whose ``bank.json`` holds ``data``: every field and, if sealed, the seal checked."""
        path = root / BANK_FILE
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
            files = _files_of(e, where) if SEAL_FIELD in data else None
            episodes.append(BankEpisode(e["recording"], e["task"], e["instruction"], e.get("seed"),
                                        e.get("behaviour", "unknown"), t_star, length, files))
        if SEAL_FIELD in data:
            if data[SEAL_FIELD] != episodes_digest(data["episodes"]):
                raise BankError(f"{path}: the episode list does not match its {SEAL_FIELD} (bank.json was edited "
                                f"after it was written: a t_star, task or other field); rebuild the bank, or reseal "
                                f"a deliberate edit with vla_scripts/build_bank.py --out {root} --seal true")
            for episode in episodes:   # sizes are cheap to check at load; contents when an episode is read
                for suffix, size, _ in episode.files:
                    file = root / f"{episode.recording}.{suffix}"
                    if not file.is_file():
                        raise BankError(f"{file}: missing (listed in {path})")
                    if file.stat().st_size != size:
                        raise BankError(f"{file}: {file.stat().st_size} bytes, {path} sealed it at {size} (the "
                                        "file was replaced or edited); restore it or rebuild the bank")
        return cls(root, str(data.get("split", "unknown")), tuple(episodes))

    @property
    def sealed(self) -> bool:
        return all(e.files is not None for e in self.episodes)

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


def _files_of(entry: dict, where: str) -> tuple[tuple[str, int, str], ...]:
    files = entry.get("files")
    if not isinstance(files, dict):
        raise BankError(f"{where}: missing field 'files' (a sealed bank lists each recording's size and sha256)")
    out = []
    for suffix in RECORDING_SUFFIXES:
        f = files.get(suffix)
        if not (isinstance(f, dict) and isinstance(f.get("size"), int) and isinstance(f.get("sha256"), str)):
            raise BankError(f"{where}: files.{suffix} must be {{\"size\": bytes, \"sha256\": hex}}, got {f!r}")
        out.append((suffix, f["size"], f["sha256"]))
    return tuple(out)


def check_recording(bank: Bank, episode: BankEpisode) -> None:
    """Refuse ``episode``'s files unless they are the ones ``bank.json`` sealed (size and sha256), by name."""
    if episode.files is None:
        raise BankError(f"{bank.root / BANK_FILE}: not sealed (no size/sha256 of {episode.recording!r}'s "
                        f"recording); seal it with vla_scripts/build_bank.py --out {bank.root} --seal true")
    for suffix, size, sha in episode.files:
        file = bank.root / f"{episode.recording}.{suffix}"
        if not file.is_file():
            raise BankError(f"{file}: missing (listed in {bank.root / BANK_FILE})")
        if file.stat().st_size != size or sha256_of(file) != sha:
            raise BankError(f"{file}: content does not match the size/sha256 {bank.root / BANK_FILE} sealed (the "
                            "file was replaced or edited); restore it or rebuild the bank")


@dataclass
class EpisodeData:
    """One bank episode ready for a policy: preprocessed frames and action tokens, one per step."""

    episode: BankEpisode
    frames: np.ndarray      # uint8 (T, S, S, 3) after the export's preprocessing
    button_ids: np.ndarray  # int64 (T,)
    mouse_ids: np.ndarray   # int64 (T,)


def read_episode(bank: Bank, episode: BankEpisode, prep: FramePreprocessing,
                 tokenizer: ActionTokenizer) -> EpisodeData:
    """Frames and actions of ``episode``, through exactly the shard builder's decode + the dataset's JPEG path
    (once its files are checked against the bank's seal)."""
    check_recording(bank, episode)
    mp4, jsonl = bank.paths(episode)
    lines = read_jsonl(jsonl)
    if len(lines) < episode.length:
        raise BankError(f"{jsonl}: {len(lines)} lines, bank.json says length {episode.length}")
    actions = jsonl_to_actions(lines[: episode.length], jsonl)
    frames = decode_frames(mp4, prep, limit=episode.length, gui_open=actions.gui_open,
                           cursor_xy=actions.cursor_xy)
    if len(frames) < episode.length:
        raise BankError(f"{mp4}: {len(frames)} frames, bank.json says length {episode.length}")
    if prep.jpeg_quality is not None:
        frames = np.stack([jpeg_roundtrip(f, int(prep.jpeg_quality)) for f in frames])
    buttons, mice = tokenizer.encode_batch(actions.keys, actions.camera)
    return EpisodeData(episode, frames, buttons.astype(np.int64), mice.astype(np.int64))
