"""draccus configs: registries of backbones and completion heads, the model config, experiment configs."""

from prismatic_cab.conf.backbones import (
    BackboneConfig,
    PaliGemma3BConfig,
    PaliGemmaTestbedConfig,
    PaliGemmaTinyConfig,
    PaliGemmaTinyWideConfig,
)
from prismatic_cab.conf.completion import (
    BinaryCompletionConfig,
    BPTCompletionConfig,
    CompletionConfig,
    HazardCompletionConfig,
    ProgressCompletionConfig,
    SignedDistanceCompletionConfig,
)
from prismatic_cab.conf.experiment import ExperimentConfig, load_experiment_config, parse_cli
from prismatic_cab.conf.model import ActionTokenConfig, ModelConfig

__all__ = [
    "BackboneConfig", "PaliGemma3BConfig", "PaliGemmaTestbedConfig", "PaliGemmaTinyConfig", "PaliGemmaTinyWideConfig",
    "CompletionConfig", "BPTCompletionConfig", "BinaryCompletionConfig", "HazardCompletionConfig",
    "ProgressCompletionConfig", "SignedDistanceCompletionConfig",
    "ActionTokenConfig", "ModelConfig", "ExperimentConfig", "load_experiment_config", "parse_cli",
]
