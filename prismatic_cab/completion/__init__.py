"""The completion object: Boundary-Phase Tokens and the baselines' per-step targets."""

from prismatic_cab.completion.bpt import READOUT_KERNELS, BPTVocab
from prismatic_cab.completion.targets import NO_EVENT, BaselineTargets, baseline_targets

__all__ = ["READOUT_KERNELS", "BPTVocab", "NO_EVENT", "BaselineTargets", "baseline_targets"]
