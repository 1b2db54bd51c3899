"""CaB-When's switching wrapper: aggregate a per-step score over L steps, trigger at one global theta.

Why one small module: the same rule (kernel, theta, L, H) is calibrated on dev (``calibration``),
replayed offline with switching OFF for E1 (``first_trigger`` / ``triggers``) and run online in
closed loop for E2 (``Switcher``). All three read the aggregation from one function, so the
offline and online triggers agree bit for bit. numpy only: no torch, no training code.

Per-step scores s_t (computed by the caller from each method's own head; these match
``prismatic_cab.models.heads`` and ``prismatic_cab.completion.BPTVocab``):

- CaB, fixed kernels: s_t = sum_y w_y p_t(y) with w = ``BPTVocab(K).weights(kernel)``,
  kernel in full / before / after / constant (triangular max(0, K - |centre(y)|), its one-sided
  halves, and 1[y != OW]). ``learnable``: s_t = sigmoid(MLP(p_t)) from
  ``prismatic_cab.eval.core.learnable_readout`` (fit on dev only, frozen for test).
- binary: s_t = sigmoid(done logit) = p_t(done). The "dwell rule" is this same L-step sum:
  S_t >= theta  <=>  mean p(done) over the last L steps >= theta / L.
- hazard: s_t = sigmoid(hazard logit); S_t is the summed hazard over the last L steps (the
  first-order cumulative hazard of the window).
- progress: s_t = max(0, K - tte) with tte = clamp(pred, 0, 1) * D (time-to-event regression).
- signed distance: s_t = max(0, K - |d|) with d = clamp(pred, -1, 1) * D (proximity of the
  regressed point estimate; the paper's mean-cancellation case).
- ``score``: a per-step score taken as given from a score file (a detector this stack did not
  train); nothing is recomputed.

Aggregation: S_t = sum_{tau = max(0, t-L+1)}^{t} s_tau -- at the episode start the sum of what
exists (fewer than L terms), computed as differences of one float64 running sum (np.cumsum is a
sequential accumulation, which ``Switcher`` repeats step by step, so both see identical S_t).
Complete(t) iff S_t >= theta.

Choices where the issue is silent (written down here):
- Steps are 0-based indices into the score stream; ``switch_steps`` holds those indices.
- After a trigger at step t the window restarts: S_{t'} for t' > t sums only scores from t+1 on.
  The hold H blocks triggers at steps t+1 .. t+H, but the scores of those steps do enter the
  restarted window (they are after the switch).
- The one-shot advance is capped at the last sub-instruction: once it is active, Complete no
  longer changes anything and ``update`` returns False (a single-task episode never switches).
- The paper bounds H < K; the rule does not know K, so only H >= 0 is checked here.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

#: readouts of a BPT posterior (``learnable`` = the dev-fit MLP).
BPT_READOUTS: tuple[str, ...] = ("full", "before", "after", "constant", "learnable")
#: per-step scores of the scalar baselines (as ``models.heads`` defines them).
BASELINE_SCORES: tuple[str, ...] = ("binary", "hazard", "progress", "signed_distance")
#: a score stream taken as given (score files of any detector).
EXTERNAL_SCORE = "score"
KNOWN_KERNELS: tuple[str, ...] = BPT_READOUTS + BASELINE_SCORES + (EXTERNAL_SCORE,)


def _is_int(x: object) -> bool:
    return isinstance(x, Integral) and not isinstance(x, bool)


def _is_real(x: object) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


@dataclass(frozen=True)
class SwitchRule:
    """One saved switching rule: which score (kernel), threshold theta, window L, hold H."""

    kernel: str
    theta: float
    L: int
    H: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.kernel, str) or self.kernel not in KNOWN_KERNELS:
            raise ValueError(f"SwitchRule.kernel must be one of {KNOWN_KERNELS}, got {self.kernel!r}")
        if not _is_real(self.theta) or not math.isfinite(float(self.theta)):
            raise ValueError(f"SwitchRule.theta must be a finite number, got {self.theta!r}")
        if not _is_int(self.L) or self.L < 1:
            raise ValueError(f"SwitchRule.L must be an integer >= 1, got {self.L!r}")
        if not _is_int(self.H) or self.H < 0:
            raise ValueError(f"SwitchRule.H must be an integer >= 0, got {self.H!r}")
        object.__setattr__(self, "theta", float(self.theta))
        object.__setattr__(self, "L", int(self.L))
        object.__setattr__(self, "H", int(self.H))

    def to_json(self) -> dict:
        return {"kernel": self.kernel, "theta": self.theta, "L": self.L, "H": self.H}

    @classmethod
    def from_json(cls, d: object, source: str) -> SwitchRule:
        """Rebuild a saved rule; any bad field is reported as ``source: field``."""
        if not isinstance(d, dict):
            raise ValueError(f"{source}: a switching rule must be a JSON object, got {type(d).__name__}")
        for field in ("kernel", "theta", "L"):
            if field not in d:
                raise ValueError(f"{source}: switching rule is missing field {field!r} "
                                 f"(expected kernel, theta, L and optionally H)")
        unknown = set(d) - {"kernel", "theta", "L", "H"}
        if unknown:
            raise ValueError(f"{source}: unknown switching-rule field(s) {sorted(unknown)}")
        try:
            return cls(kernel=d["kernel"], theta=d["theta"], L=d["L"], H=d.get("H", 0))
        except ValueError as e:
            field = str(e).split(" ", 1)[0].replace("SwitchRule.", "")
            raise ValueError(f"{source}: field {field!r}: {e}") from None


def _as_stream(scores: np.ndarray) -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 1:
        raise ValueError(f"a score stream must be 1-D (one score per step), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("a score stream must be finite (found NaN or inf)")
    return s


def aggregate(scores: np.ndarray, L: int) -> np.ndarray:
    """Causal L-step sums S_t = s_{t-L+1} + ... + s_t (fewer terms for t < L-1), float64."""
    if not _is_int(L) or L < 1:
        raise ValueError(f"aggregation window L must be an integer >= 1, got {L!r}")
    s = _as_stream(scores)
    running = np.cumsum(s)
    out = running.copy()
    if s.size > L:
        out[L:] = running[L:] - running[:-L]
    return out


def triggers(scores: np.ndarray, rule: SwitchRule) -> np.ndarray:
    """Complete(t) for every step with switching OFF (E1): S_t >= theta, bool array."""
    return aggregate(scores, rule.L) >= rule.theta


def first_trigger(scores: np.ndarray, rule: SwitchRule) -> int | None:
    """First step where Complete(t) fires, or None (the switch step of the first sub-instruction)."""
    fired = triggers(scores, rule)
    return int(np.argmax(fired)) if fired.any() else None


class Switcher:
    """Online, per-episode CaB-When wrapper: feed one score per step, it advances the active index."""

    def __init__(self, rule: SwitchRule, num_subtasks: int) -> None:
        if not isinstance(rule, SwitchRule):
            raise TypeError(f"Switcher needs a SwitchRule, got {type(rule).__name__}")
        if not _is_int(num_subtasks) or num_subtasks < 1:
            raise ValueError(f"num_subtasks must be an integer >= 1, got {num_subtasks!r}")
        self.rule = rule
        self.num_subtasks = int(num_subtasks)
        self._active = 0
        self._step = -1
        self._switch_steps: list[int] = []
        self._hold_until = -1  # triggers are blocked at steps <= this
        self._restart_window()

    def _restart_window(self) -> None:
        self._running = 0.0
        # running sums of the last L steps, so S_t = running_t - running_{t-L} (as in ``aggregate``)
        self._history: deque[float] = deque(maxlen=self.rule.L)

    @property
    def active(self) -> int:
        """Index of the active sub-instruction."""
        return self._active

    @property
    def switch_steps(self) -> list[int]:
        """Steps at which the active index advanced (a copy)."""
        return list(self._switch_steps)

    @property
    def step(self) -> int:
        """Index of the last step fed to ``update`` (-1 before the first)."""
        return self._step

    def update(self, s_t: float) -> bool:
        """Consume the score of the next step; True iff the active sub-instruction advances now."""
        if not _is_real(s_t) or not math.isfinite(float(s_t)):
            raise ValueError(f"score must be a finite number, got {s_t!r}")
        self._step += 1
        if self._active >= self.num_subtasks - 1:
            return False
        previous = self._history[0] if len(self._history) == self.rule.L else 0.0
        self._running = float(np.float64(self._running) + np.float64(s_t))
        self._history.append(self._running)
        S_t = self._running - previous
        if self._step <= self._hold_until or S_t < self.rule.theta:
            return False
        self._active += 1
        self._switch_steps.append(self._step)
        self._hold_until = self._step + self.rule.H
        self._restart_window()
        return True
