"""Completion-head registry: CaB's BPT posterior and the four scalar baselines of the paper.

Every head reads the same per-step readout positions of the same backbone; only CaB (with
``how_on``) lets actions condition on its output.

"K" had three meanings; each is now its own field: ``bpt.K`` is the BPT window radius (the
vocabulary), ``progress``/``signed-distance`` ``score_radius`` is the radius of the switching
score max(0, R - |.|), and the crop's post-event window is ``crop.bpt_window`` of the shard build.
``bpt_label_window`` says which window a head needs its batches' BPT labels computed with (None:
it reads no BPT label), so no caller guesses it.
"""

from __future__ import annotations

from dataclasses import dataclass

from draccus import ChoiceRegistry

from prismatic_cab.conf.validation import require


@dataclass
class CompletionConfig(ChoiceRegistry):
    @classmethod
    def default_choice_name(cls) -> str:
        return "bpt"

    @property
    def head_id(self) -> str:
        return self.get_choice_name(type(self))

    @property
    def conditions_actions(self) -> bool:
        """Whether action tokens may see the completion token (CaB-How); baselines never do."""
        return False

    @property
    def bpt_label_window(self) -> int | None:
        """BPT window the batches' BPT labels must use; None: this head reads no BPT label (How-OFF wiring)."""
        return None


@CompletionConfig.register_subclass("bpt")
@dataclass
class BPTCompletionConfig(CompletionConfig):
    K: int = 20                          # BPT window radius in steps (|Y| = 2*floor((K-1)/2) + 2)
    how_on: bool = True                  # CaB-How: actions attend the same step's BPT token (False = How-OFF)
    # How-ON training: P(PHASE_t gets a token sampled from p_t instead of the label); 0 = off (paper)
    scheduled_sampling: float = 0.0

    def __post_init__(self) -> None:
        require(isinstance(self.K, int) and self.K >= 2, "model.completion.K", "an integer >= 2", self.K)
        p = self.scheduled_sampling
        require(isinstance(p, (int, float)) and not isinstance(p, bool) and 0.0 <= p <= 1.0,
                "model.completion.scheduled_sampling", "a probability in [0, 1]", p)
        require(p == 0.0 or self.how_on, "model.completion.scheduled_sampling",
                "0 with how_on false (How-OFF feeds no BPT token to sample)", p)

    @property
    def conditions_actions(self) -> bool:
        return self.how_on

    @property
    def bpt_label_window(self) -> int | None:
        return self.K


@CompletionConfig.register_subclass("binary")
@dataclass
class BinaryCompletionConfig(CompletionConfig):
    """Done/not-done logit (done once t >= t*); score = P(done), switched by a dwell rule."""


@CompletionConfig.register_subclass("hazard")
@dataclass
class HazardCompletionConfig(CompletionConfig):
    """Discrete-time hazard P(event at t | not before t); score = hazard, summed over L by the wrapper."""


@dataclass
class _RegressionCompletionConfig(CompletionConfig):
    horizon: int = 200                   # regression clip D in steps (targets are divided by D)
    score_radius: int = 20               # R of the switching score max(0, R - |.|), in steps

    def __post_init__(self) -> None:
        require(isinstance(self.horizon, int) and self.horizon > 0, "model.completion.horizon",
                "a positive integer", self.horizon)
        require(isinstance(self.score_radius, int) and self.score_radius > 0, "model.completion.score_radius",
                "a positive integer", self.score_radius)


@CompletionConfig.register_subclass("progress")
@dataclass
class ProgressCompletionConfig(_RegressionCompletionConfig):
    """Step-to-event regression clip(t* - t, 0, D), pre-event only (STG); score = max(0, R - tte)."""


@CompletionConfig.register_subclass("signed-distance")
@dataclass
class SignedDistanceCompletionConfig(_RegressionCompletionConfig):
    """Signed distance regression clip(t - t*, -D, D); score = max(0, R - |d|)."""
