"""An exported policy as evaluation sees it: the model, its tokenizer, its frame preprocessing and its method names.

Everything evaluation needs about a method comes from the export folder alone (``config.json``
holds the model config and the preprocessing its training data used), so a table row can always
be traced back to one export. Method names: the export folder's name (or one given), and for BPT
exports one row per readout kernel, ``NAME/kernel``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from prismatic_cab.data.frame_history import history_lines, history_span
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.export.loader import load_exported_policy
from prismatic_cab.models import get_text_tokenizer
from prismatic_cab.models.text import pad_instructions


@dataclass
class EvalPolicy:
    name: str
    export_dir: Path
    policy: torch.nn.Module
    preprocessing: FramePreprocessing
    text_tokenizer: object

    @classmethod
    def load(cls, export_dir: str | Path, name: str | None = None, device: str = "cpu") -> EvalPolicy:
        export_dir = Path(export_dir)
        policy = load_exported_policy(export_dir, device=device)
        config_path = export_dir / "config.json"
        config = json.loads(config_path.read_text())
        if "preprocessing" not in config:
            raise ValueError(f"{config_path}: no 'preprocessing' block (exported before evaluation existed; "
                             "re-export the checkpoint with vla_scripts/export.py)")
        block = config["preprocessing"]
        prep = FramePreprocessing.from_json(block, f"{config_path}: preprocessing")
        image_size = policy.vlm.config.vision_config.image_size
        if prep.frame_size != image_size:
            raise ValueError(f"{config_path}: preprocessing.frame_size {prep.frame_size} != the model's "
                             f"image size {image_size}")
        return cls(name or export_dir.resolve().name, export_dir, policy, prep, get_text_tokenizer(policy.cfg))

    # --- what the method is --------------------------------------------------------------------
    @property
    def weights_sha256(self) -> str:
        """The export's weight hash (its manifest's, verified at load): which weights a result came from."""
        return json.loads((self.export_dir / "manifest.json").read_text())["sha256"]

    @property
    def head(self) -> str:
        """The completion head as calibration files name it: bpt, binary, hazard, progress, signed_distance."""
        return self.policy.cfg.completion.head_id.replace("-", "_")

    @property
    def is_bpt(self) -> bool:
        return self.policy.is_bpt

    @property
    def how_on(self) -> bool:
        return bool(self.policy.cfg.completion.conditions_actions)

    @property
    def bpt_window(self) -> int | None:
        """The BPT window radius K (None for scalar baselines)."""
        return self.policy.completion_head.vocab.K if self.is_bpt else None

    @property
    def num_frames(self) -> int:
        return self.policy.cfg.num_frames

    @property
    def frame_spacing(self) -> int:
        return self.policy.cfg.frame_spacing

    @property
    def history_span(self) -> int:
        """How many of the latest frames a rollout keeps: the stack reaches back this far (``data.frame_history``)."""
        return history_span(self.num_frames, self.frame_spacing)

    @property
    def device(self) -> torch.device:
        return next(self.policy.parameters()).device

    def method_names(self, readouts: tuple[str, ...] = ("full",)) -> list[str]:
        """Table rows this export contributes: ``NAME/kernel`` per readout for BPT, ``NAME`` otherwise."""
        return [f"{self.name}/{r}" for r in readouts] if self.is_bpt else [self.name]

    def readout_scores(self, posteriors: np.ndarray, readout: str = "full", learnable=None) -> np.ndarray:
        """s_t from BPT posteriors (..., |Y|) for one readout: a fixed kernel, or the learnable one fit on dev."""
        if readout == "learnable":
            if learnable is None:
                raise ValueError("the learnable readout needs the readout fit on the dev bank")
            return np.asarray(learnable(posteriors), dtype=np.float64)
        return self.policy.completion_head.vocab.score(posteriors, readout)

    def score_kind(self, readout: str = "full") -> str:
        """The rule's ``kernel`` field: the BPT readout, or the baseline head's score."""
        return readout if self.is_bpt else self.head

    # --- inputs ----------------------------------------------------------------------------------
    def encode_instructions(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        max_len = self.policy.cfg.max_text_len
        ids, mask = pad_instructions([self.text_tokenizer.encode_instruction(t, max_len) for t in texts],
                                     self.text_tokenizer.pad_id)
        return ids.to(self.device), mask.to(self.device)

    def stack_frames(self, history: list[np.ndarray]) -> np.ndarray:
        """The F frames ``frame_spacing`` apart ending at the newest preprocessed one, oldest first; before the
        episode's first frame the first one repeats (as training and E1 scoring: ``data.frame_history``).
        ``history`` is the episode's frames from step 0, or at least its latest ``history_span``."""
        if not history:
            raise ValueError("stack_frames: the history holds no frame")
        return np.stack([history[i] for i in history_lines(len(history) - 1, self.num_frames, self.frame_spacing)])
