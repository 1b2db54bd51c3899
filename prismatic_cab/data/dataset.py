"""Map-style dataset over (segment, decision step) examples stored in ``build_shards`` output.

An example is the F frames ending at t, ``frame_spacing`` steps apart (``data.frame_history``: the rule evaluation
uses too; earlier frames padded with the segment's first frame),
one instruction paraphrase (chosen from (seed, segment, t)), and the C-step chunk targets
t..t+C-1: button/mouse ids, BPT labels, the signed distance d = t - t* for the baselines, and a
step mask for steps past the segment. With ``t_star_jitter`` a > 0 (the paper's timestamp-jitter
ablation) every label of example i (BPT ids and the baselines' d) uses t* + eps, eps ~ Unif{-a..a}
drawn from (seed, i) alone, so the global batch stays a pure function of (seed, step) and resume
is exact. The crop was cut at build time around the clean t*, so the jittered t* is clipped to the
stored segment [start, stop - 1]; the decision steps (which examples exist) are not moved. A "no event"
segment (t* null: ``crop.negatives_per_recording``) labels every step d = ``NO_EVENT`` (never jittered). With
``window_repeat`` r > 1 (issue 18's class-balance flag) every example whose decision step lies in its event's
BPT window (|t - t*| < K, clean t*) is listed r times, so the seeded epoch permutation draws it r times as often.
With ``rare_button_repeat`` b > 1 (issue 18's rare-key flag) every example whose first button label is a rare class
of its task (a share below ``rare_button_share`` of that task's examples: the once-per-episode inventory key, a single
``use``) is listed b times; with ``change_repeat`` c > 1 (issue 18's keyframe flag, after Wen et al. 2021's
keyframe-focused imitation) every example whose first button label differs from its previous line's, or that
starts its recording (t = 0: the step where craft opens its inventory), is listed c times -- the decisions a policy
that copies its last action gets wrong. The repeats multiply; ``task_balance`` (issue 18's task-balance flag) then
lists every example of a task round(largest task's count / its count) times, so a task of short crops (craft) holds
about the share of a long-search task. These lists are functions of the shards alone, so resume stays exact. With
``history_dropout`` p > 0 (issue 18's copycat flag) example i shows, with
probability p drawn from (seed, i) alone, frame t in all F slots: a stack without motion, so the action cannot be
copied from the motion the earlier frames show (behaviour cloning's copycat shortcut). With
``post_event_actions`` false (issue 18's flag) the action targets of steps after the (label) t* are masked out
(``action_mask``): those steps still train the completion head, but the policy is not taught the expert's
after-completion wandering, which for craft looks like its first step under the same instruction. With
``no_event_actions`` false (issue 18's flag) a "no event" segment trains no action target at all: a policy's
failing rollout recorded with its own executed actions teaches the completion head what is *not* a completion
without teaching the policy to act that way. Reads
use the shard indexes' byte ranges (two seeks, no tar scan), from a local folder or an fsspec URL
(``data/shards/storage.py``); a corrupt sample raises ``ShardError`` naming the shard and the key.
"""

from __future__ import annotations

import os
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import torch

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.completion.targets import NO_EVENT
from prismatic_cab.data.frame_history import history_lines, history_span
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.shards.format import decode_jpeg, load_npy
from prismatic_cab.data.shards.storage import ShardFolder
from prismatic_cab.data.tasks import get_task
from prismatic_cab.models.text import TextTokenizer
from prismatic_cab.util.cli import RankLocalError

_JITTER_STREAM = 0x7157  # keeps the jitter draws apart from any other (seed, index)-keyed draw
_HISTORY_STREAM = 0x4D15  # and the history-dropout draws


class ShardError(RankLocalError):
    """A corrupt or truncated sample, naming the shard, the sample and its first bad member. A refusal (one
    ``error:`` line, exit 2; ``util.cli``), printed by the rank that read it, also from a DataLoader worker."""


def load_manifest(root: str | Path) -> dict:
    folder = ShardFolder(root)
    if not folder.exists("manifest.json"):
        raise FileNotFoundError(f"no manifest.json in {root} (run vla_scripts/build_shards.py first)")
    return folder.read_json("manifest.json")


class CropDataset(torch.utils.data.Dataset):
    def __init__(self, root: str | Path, split: str, tokenizer: TextTokenizer, num_frames: int, chunk_len: int,
                 bpt_window: int, max_text_len: int, frame_size: int, seed: int = 0,
                 drop_null_actions: bool = True, t_star_jitter: int = 0, window_repeat: int = 1,
                 rare_button_repeat: int = 1, rare_button_share: float = 0.05, change_repeat: int = 1,
                 history_dropout: float = 0.0, post_event_actions: bool = True, no_event_actions: bool = True,
                 task_balance: bool = False, frame_spacing: int = 1) -> None:
        if not isinstance(t_star_jitter, int) or t_star_jitter < 0:
            raise ValueError(f"data.t_star_jitter: expected an integer >= 0, got {t_star_jitter!r}")
        if not isinstance(window_repeat, int) or window_repeat < 1:
            raise ValueError(f"data.window_repeat: expected an integer >= 1, got {window_repeat!r}")
        if not isinstance(rare_button_repeat, int) or rare_button_repeat < 1:
            raise ValueError(f"data.rare_button_repeat: expected an integer >= 1, got {rare_button_repeat!r}")
        if not isinstance(change_repeat, int) or change_repeat < 1:
            raise ValueError(f"data.change_repeat: expected an integer >= 1, got {change_repeat!r}")
        if not 0.0 < rare_button_share < 1.0:
            raise ValueError(f"data.rare_button_share: expected a share in (0, 1), got {rare_button_share!r}")
        if not 0.0 <= history_dropout < 1.0:
            raise ValueError(f"data.history_dropout: expected a probability in [0, 1), got {history_dropout!r}")
        self.t_star_jitter, self.history_dropout = t_star_jitter, history_dropout
        self.post_event_actions, self.no_event_actions = post_event_actions, no_event_actions
        self.folder = ShardFolder(root)
        manifest = load_manifest(root)
        if manifest["build"]["frame_size"] != frame_size:
            raise ValueError(f"{self.folder.path('manifest.json')}: frames are {manifest['build']['frame_size']}px, "
                             f"the model expects {frame_size}px")
        self.preprocessing = FramePreprocessing.from_manifest(manifest, str(self.folder.path("manifest.json")))
        span, stored = history_span(num_frames, frame_spacing), manifest["build"]["crop"]["context_frames"]
        if stored < span:
            raise ValueError(f"{self.folder.path('manifest.json')}: build.crop.context_frames is {stored}, but "
                             f"model.num_frames={num_frames} at model.frame_spacing={frame_spacing} reaches back "
                             f"{span} lines; rebuild the shards with --crop.context_frames {span} (else steps near a "
                             "segment's start would see other frames than evaluation shows them)")
        self.tokenizer, self.num_frames, self.chunk_len = tokenizer, num_frames, chunk_len
        self.frame_spacing = frame_spacing
        self.vocab, self.max_text_len, self.seed = BPTVocab(bpt_window), max_text_len, seed
        self.segments: list[dict] = []
        for shard in manifest["shards"]:
            index = self.folder.read_json(shard["index"])
            for sample in index["samples"]:
                if split == "all" or sample["meta"]["split"] == split:
                    self.segments.append({"shard": shard["name"], **sample})
        self._files: dict[str, object] = {}
        self._tables: dict[int, np.ndarray] = {}
        self._pid = os.getpid()
        steps = []
        for seg in self.segments:
            m = seg["meta"]
            ts = np.arange(m["decision_lo"], m["decision_hi"] + 1)
            if drop_null_actions and m["null_decisions"]:
                ts = ts[~np.isin(ts, m["null_decisions"])]
            steps.append(ts)
        repeats = [np.ones(len(ts), dtype=np.int64) for ts in steps]
        if window_repeat > 1:
            for ts, rep, seg in zip(steps, repeats, self.segments):
                if seg["meta"]["t_star"] is not None:
                    rep[np.abs(ts - int(seg["meta"]["t_star"])) < bpt_window] *= window_repeat
        if rare_button_repeat > 1 or change_repeat > 1:
            now, before = self._decision_buttons(steps)
            if rare_button_repeat > 1:
                for rep, rare in zip(repeats, self._rare_first_buttons(now, rare_button_share)):
                    rep[rare] *= rare_button_repeat
            if change_repeat > 1:
                for rep, ts, a, b in zip(repeats, steps, now, before):
                    rep[(a != b) | (ts == 0)] *= change_repeat   # a label change, or the recording's first line
        if task_balance:
            for rep, factor in zip(repeats, self._task_balance_factors(repeats)):
                rep *= factor
        rows = [np.stack([np.full_like(ts, s), ts], 1).repeat(rep, axis=0)
                for s, (ts, rep) in enumerate(zip(steps, repeats))]
        self.examples = np.concatenate(rows) if rows else np.zeros((0, 2), dtype=np.int64)

    def _task_balance_factors(self, repeats: list[np.ndarray]) -> list[int]:
        """Per segment, round(largest task's listed examples / its task's listed examples) (``task_balance``)."""
        listed: Counter = Counter()
        for seg, rep in zip(self.segments, repeats):
            listed[seg["meta"]["task"]] += int(rep.sum())
        largest = max(listed.values(), default=0)
        return [max(1, round(largest / listed[seg["meta"]["task"]])) if listed[seg["meta"]["task"]] else 1
                for seg in self.segments]

    def _decision_buttons(self, steps: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Per segment, the button label of each decision step t and of line t - 1 (clipped to the segment's first
        stored line), from one read of each action table."""
        now, before = [], []
        for s, (seg, ts) in enumerate(zip(self.segments, steps)):
            table, start = self._actions(s, seg), seg["meta"]["start"]
            now.append(table[ts - start, 0])
            before.append(table[np.maximum(ts - 1, start) - start, 0])
        return now, before

    def _rare_first_buttons(self, firsts: list[np.ndarray], share: float) -> list[np.ndarray]:
        """Per segment, which of its decision steps' first button labels ``firsts`` have a share below ``share``
        among the decision steps of the segment's task."""
        counts: dict[str, Counter] = {}
        for seg, ids in zip(self.segments, firsts):
            counts.setdefault(seg["meta"]["task"], Counter()).update(ids.tolist())
        out = []
        for seg, ids in zip(self.segments, firsts):
            task = counts[seg["meta"]["task"]]
            total = sum(task.values())
            out.append(np.isin(ids, [button for button, n in task.items() if n < share * total]))
        return out

    def __len__(self) -> int:
        return len(self.examples)

    @property
    def root(self) -> str:
        """The shard folder as given: a local path or an fsspec URL."""
        return self.folder.root

    def _read(self, seg: dict, member: str, lo: int = 0, hi: int | None = None) -> bytes:
        if os.getpid() != self._pid:  # a forked worker shares no file offsets or HTTP sessions with its parent
            self._files, self._pid = {}, os.getpid()
            self.folder = ShardFolder(self.folder.root)
        handle = self._files.get(seg["shard"])
        if handle is None:
            handle = self._files[seg["shard"]] = self.folder.open(seg["shard"])
        offset, size = seg["members"][member]
        hi = size if hi is None else hi
        data = handle.read(offset + lo, hi - lo)
        if len(data) != hi - lo:
            raise ShardError(f"{self.folder.path(seg['shard'])}: sample {seg['key']}: {member} is truncated")
        return data

    def _actions(self, s: int, seg: dict) -> np.ndarray:
        """The segment's (n, 3) action table, cached: consecutive examples share segments."""
        table = self._tables.get(s)
        if table is None:
            if len(self._tables) >= 256:
                self._tables.pop(next(iter(self._tables)))
            try:
                table = load_npy(self._read(seg, "actions.npy"))
            except ShardError:
                raise
            except Exception as err:  # numpy decoding errors
                raise ShardError(f"{self.folder.path(seg['shard'])}: sample {seg['key']}: actions.npy: corrupt data "
                                 f"({err})") from err
            self._tables[s] = table
        return table

    def action_targets(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Example ``index``'s chunk targets without its frames: (button ids, mouse ids, step mask), each (C,)."""
        s, t = (int(x) for x in self.examples[index])
        seg = self.segments[s]
        meta = seg["meta"]
        table = self._actions(s, seg)
        steps = t + np.arange(self.chunk_len)
        valid = steps < meta["stop"]
        rows = np.clip(steps, None, meta["stop"] - 1) - meta["start"]
        return np.where(valid, table[rows, 0], 0), np.where(valid, table[rows, 1], 0), valid

    def trained_action_targets(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``action_targets`` with the mask the loss trains on (``action_mask``): the steps after the label t*
        dropped when ``post_event_actions`` is false, every step of a "no event" segment when ``no_event_actions`` is
        false. The dev pass's action controls read these, so a dev loss and
        its control count the same targets."""
        button_ids, mouse_ids, valid = self.action_targets(index)
        return button_ids, mouse_ids, self._trained(valid, self.label_offsets(index))

    def label_offsets(self, index: int) -> np.ndarray:
        """d = t - t* of example ``index``'s chunk steps against its label t*; ``NO_EVENT`` (negative: every step
        before the event) for a "no event" segment."""
        s, t = (int(x) for x in self.examples[index])
        steps = t + np.arange(self.chunk_len)
        label_t_star = self.label_t_star(index, self.segments[s]["meta"])
        return np.full_like(steps, NO_EVENT) if label_t_star is None else steps - label_t_star

    def _trained(self, valid: np.ndarray, offsets_d: np.ndarray) -> np.ndarray:
        trained = valid if self.post_event_actions else valid & ~(offsets_d > 0)
        return trained if self.no_event_actions else trained & (offsets_d != NO_EVENT)

    def task_of(self, index: int) -> str:
        """The task id of example ``index``'s segment (the instruction it is shown is one of its paraphrases)."""
        return self.segments[int(self.examples[index][0])]["meta"]["task"]

    def label_t_star(self, index: int, meta: dict) -> int | None:
        """The t* example ``index``'s labels use: the stored one, or jittered from (seed, index) and clipped
        to the stored segment; None for a "no event" segment."""
        if meta["t_star"] is None:
            return None
        t_star = int(meta["t_star"])
        a = self.t_star_jitter
        if a == 0:
            return t_star
        eps = int(np.random.default_rng([self.seed, int(index), _JITTER_STREAM]).integers(-a, a + 1))
        return min(max(t_star + eps, int(meta["start"])), int(meta["stop"]) - 1)

    def drops_history(self, index: int) -> bool:
        """Whether example ``index`` shows frame t in every slot (``history_dropout``; a draw from (seed, index))."""
        return bool(np.random.default_rng([self.seed, int(index), _HISTORY_STREAM]).random() < self.history_dropout)

    def __getitem__(self, index: int) -> dict:
        s, t = (int(x) for x in self.examples[index])
        seg = self.segments[s]
        meta = seg["meta"]
        try:
            offsets = meta["frame_offsets"]
            lines = history_lines(t, self.num_frames, self.frame_spacing, first=meta["start"])
            if self.history_dropout and self.drops_history(index):
                lines = [t] * self.num_frames
            frames = np.stack([decode_jpeg(self._read(seg, "frames.jpgs", offsets[i - meta["start"]],
                                                      offsets[i - meta["start"] + 1])) for i in lines])
        except ShardError:
            raise
        except Exception as err:  # PIL / numpy decoding errors
            raise ShardError(f"{self.folder.path(seg['shard'])}: sample {seg['key']}: frames.jpgs: corrupt data "
                             f"({err})") from err
        button_ids, mouse_ids, valid = self.action_targets(index)
        offsets_d = self.label_offsets(index)
        task = get_task(meta["task"])
        choice = zlib.crc32(f"{self.seed}/{s}/{t}".encode()) % len(task.instructions)
        return {
            "frames": frames,
            "text_ids": self.tokenizer.encode_instruction(task.instructions[choice], self.max_text_len),
            "button_ids": button_ids,
            "mouse_ids": mouse_ids,
            "bpt_ids": self.vocab.labels(offsets_d),
            "event_offset": offsets_d,
            "step_mask": valid,
            "action_mask": self._trained(valid, offsets_d),
        }
