"""Top-level experiment config shared by every script (``--config_path configs/X.yaml`` + dotted overrides)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence, TypeVar

import draccus

from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.conf.yaml_check import check_cli_choices, check_yaml_config

T = TypeVar("T")


@dataclass
class ExperimentConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    seed: int = 7                        # global seed (data order, sampling); the backbone init has its own seed


def load_experiment_config(config_class: type[T], config_path: str | Path | None = None,
                           args: Sequence[str] = ()) -> T:
    """Parse a config from a YAML file plus dotted overrides; errors name the file and the field."""
    if config_path is not None and not Path(config_path).is_file():
        raise FileNotFoundError(f"config file not found: {config_path}")
    if config_path is not None:
        check_yaml_config(config_class, config_path)
    check_cli_choices(config_class, list(args))
    try:
        return draccus.parse(config_class=config_class, config_path=config_path, args=list(args))
    except (ValueError, draccus.utils.ParsingError) as err:
        cause = err.__cause__ or err
        where = f" in {config_path}" if config_path else ""
        raise ValueError(f"invalid config{where}: {cause}") from err


def parse_cli(config_class: type[T], argv: Sequence[str]) -> T:
    """``[--config_path FILE] [--dotted.field value ...]`` -> config; the file is optional."""
    argv = list(argv)
    config_path = None
    if "--config_path" in argv:
        i = argv.index("--config_path")
        if i + 1 >= len(argv):
            raise ValueError("--config_path needs a YAML file")
        config_path = argv[i + 1]
        del argv[i : i + 2]
    return load_experiment_config(config_class, config_path, argv)
