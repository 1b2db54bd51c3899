"""Checks a YAML config file *before* draccus parses it, so every mistake is one line naming file and field.

Why: draccus reports an empty file as ``TypeError``/``AttributeError``, a YAML syntax error over
several lines, and a mistyped registry id (``type: paligema-tiny``) as just ``'paligema-tiny'``.
Here the file must be a YAML mapping, and every ``type:`` under a registry field must be one of
that registry's ids; ``check_cli_choices`` does the same for ``--x.type`` overrides, so a typo
there is one line too instead of argparse's usage block.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import yaml
from draccus import ChoiceRegistry


def check_yaml_config(config_class: type, path: str | Path) -> None:
    """Raise ``ValueError('<file>: ...')`` for an unreadable, empty or non-mapping file or an unknown registry id."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ValueError(f"{where}: invalid YAML ({problem})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot read config file ({err})") from None
    if data is None:
        raise ValueError(f"{path}: empty config file (expected a YAML mapping of fields, e.g. 'model: ...')")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a YAML mapping of fields at the top level, got a {type(data).__name__}")
    _check_choices(config_class, data, "", path)


def check_cli_choices(config_class: type, args: list[str]) -> None:
    """``--a.b.type ID`` overrides must name a registered id: ``ValueError('--a.b.type: expected one of ...')``."""
    tree: dict = {}
    for i, arg in enumerate(args):
        if not arg.startswith("--"):
            continue
        key, _, value = arg[2:].partition("=")
        if not key.endswith(".type") and key != "type":
            continue
        if not value and i + 1 < len(args):
            value = args[i + 1]
        node = tree
        for part in key.split(".")[:-1]:
            node = node.setdefault(part, {})
        node["type"] = value
    _check_choices(config_class, tree, "", "command line", flag="--")


def _check_choices(cls: type, data: dict, prefix: str, path, flag: str = "") -> None:
    if not dataclasses.is_dataclass(cls):
        return
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        value = data.get(f.name)
        kind = hints.get(f.name)
        if not isinstance(value, dict) or not isinstance(kind, type):
            continue
        name = f"{prefix}{f.name}"
        if issubclass(kind, ChoiceRegistry):
            choices = kind.get_known_choices()
            chosen = value.get("type", kind.default_choice_name() if hasattr(kind, "default_choice_name") else None)
            if chosen not in choices:
                raise ValueError(f"{path}: {flag}{name}.type: expected one of {sorted(choices)}, got {chosen!r}")
            kind = choices[chosen]
        _check_choices(kind, value, f"{name}.", path, flag)
