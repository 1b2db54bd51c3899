"""The policy model config: backbone + completion head + action tokens + sequence shape.

``freeze_vision`` is explicit because the testbed has no pretrained SigLIP: a random frozen tower
is a fixed random feature map, so issue 11 compares frozen and trained towers (default: frozen, as
the paper). The text embedding and tied text head stay frozen either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from prismatic_cab.conf.backbones import BackboneConfig, PaliGemmaTinyConfig
from prismatic_cab.conf.completion import BPTCompletionConfig, CompletionConfig
from prismatic_cab.conf.validation import require

#: The button heads ``models.button_heads`` builds (kept here so a config fails before a model is built).
BUTTON_HEAD_KINDS = ("joint", "factorised")


@dataclass
class ActionTokenConfig:
    camera_binsize: float = 1.0          # mu-law camera bins (JarvisVLA / paper: 1, 10, 20 -> 21x21 = 441)
    camera_maxval: float = 10.0          # camera angles are clipped to +-camera_maxval degrees
    camera_mu: float = 20.0              # mu of the mu-law camera quantisation

    def __post_init__(self) -> None:
        for name in ("camera_binsize", "camera_maxval", "camera_mu"):
            require(getattr(self, name) > 0, f"model.actions.{name}", "a positive number", getattr(self, name))
        n = 2 * self.camera_maxval / self.camera_binsize
        require(abs(n - round(n)) < 1e-9, "model.actions.camera_binsize",
                f"a divisor of 2*camera_maxval={2 * self.camera_maxval}", self.camera_binsize)


@dataclass
class ModelConfig:
    backbone: BackboneConfig = field(default_factory=PaliGemmaTinyConfig)
    completion: CompletionConfig = field(default_factory=BPTCompletionConfig)
    actions: ActionTokenConfig = field(default_factory=ActionTokenConfig)

    num_frames: int = 4                  # F most recent RGB frames in the prefix
    frame_spacing: int = 1               # S steps between stacked frames (1 = contiguous, the paper's; issue 18's
    #                                      history lever: ``data.frame_history``); shards need crop.context_frames
    #                                      >= (F - 1) * S + 1
    chunk_len: int = 6                   # C action steps per training example
    inference_chunk_len: int = 4         # steps decoded per policy call at evaluation
    max_text_len: int = 48               # instruction tokens kept (incl. BOS and the newline)
    label_smoothing: float = 0.0         # on the BPT/button/mouse cross-entropies
    freeze_vision: bool = True           # paper: the SigLIP tower is frozen; False trains (and exports) it too
    button_head: str = "joint"           # joint: one softmax over the 4,321 key combinations (VPT, the paper);
    #                                      factorised: one softmax per key group + an inventory bit (issue 18's
    #                                      acting lever: the joint mode splits a key's mass over its combinations)
    camera_target_sigma: float = 0.0     # 0: one-hot camera targets (VPT, the paper); > 0: each mouse target spread
    #                                      as a 2-D Gaussian of this sd, in bins, over the (pitch, yaw) bin grid, so
    #                                      a near miss costs less than a turn the wrong way (issue 18's bearing lever;
    #                                      the dev pass also logs the one-hot loss, dev_loss_mouse_onehot)

    def __post_init__(self) -> None:
        for name in ("num_frames", "frame_spacing", "chunk_len", "inference_chunk_len", "max_text_len"):
            value = getattr(self, name)
            require(isinstance(value, int) and value >= 1, f"model.{name}", "an integer >= 1", value)
        require(isinstance(self.freeze_vision, bool), "model.freeze_vision", "true or false", self.freeze_vision)
        require(self.button_head in BUTTON_HEAD_KINDS, "model.button_head", f"one of {list(BUTTON_HEAD_KINDS)}",
                self.button_head)
        require(0.0 <= self.label_smoothing < 1.0, "model.label_smoothing", "a float in [0, 1)", self.label_smoothing)
        sigma = self.camera_target_sigma
        require(isinstance(sigma, (int, float)) and not isinstance(sigma, bool) and math.isfinite(sigma) and sigma >= 0,
                "model.camera_target_sigma", "a finite float >= 0 (bins; 0 = one-hot targets)", sigma)
