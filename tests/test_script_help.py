"""Every script in ``vla_scripts/`` parses a draccus dataclass config (``conf.experiment.parse_cli``) and its
``--help`` lists every config field with a meaning (draccus takes it from the field's comment).

In-process and fast: each script is imported from its file and its ``main(["--help"])`` is run, with
``draccus.parse`` watched to learn which config class the script parses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import io
import re
import sys
import typing
from pathlib import Path

import draccus
import pytest

from prismatic_cab.conf import experiment

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for p in (ROOT / "vla_scripts").glob("*.py"))
OPTION = re.compile(r"^  (--[\w.]+)(?: (\S+))?(.*)$")


def field_options(cls: type, prefix: str = "") -> set[str]:
    """``--dotted.name`` of every field of a config class, nested dataclasses included."""
    hints = typing.get_type_hints(cls)
    found = set()
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            found |= field_options(kind, f"{prefix}{f.name}.")
        else:
            found.add(f"--{prefix}{f.name}")
    return found


def help_texts(text: str) -> dict[str, str]:
    """Option -> its help text in draccus's ``--help`` output (on the option's line or the lines below it)."""
    lines, helps = text.splitlines(), {}
    for i, line in enumerate(lines):
        match = OPTION.match(line)
        if not match:
            continue
        body = [match.group(3).strip()]
        for below in lines[i + 1:]:
            if not below.startswith("    ") or below.strip().startswith("-"):
                break
            body.append(below.strip())
        helps.setdefault(match.group(1), []).append(" ".join(b for b in body if b))
    return helps


def run_help(script: Path, monkeypatch) -> tuple[type, str]:
    name = f"help_{script.stem}"
    spec = importlib.util.spec_from_file_location(name, script)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, module)
    spec.loader.exec_module(module)
    parsed = []
    real_parse = draccus.parse

    def watch(config_class, **kw):
        parsed.append(config_class)
        return real_parse(config_class=config_class, **kw)

    monkeypatch.setattr(experiment.draccus, "parse", watch)
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code in (0, None), f"{script.name} --help exited {stop.value.code}"
    assert len(parsed) == 1, f"{script.name}: expected one parse_cli call, saw {parsed}"
    return parsed[0], out.getvalue()


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_help_lists_every_field_with_a_meaning(script, monkeypatch):
    config_class, text = run_help(script, monkeypatch)
    assert config_class.__module__.startswith("prismatic_cab."), \
        f"{script.name}: its config {config_class.__qualname__} is defined in the script, not the package"
    helps = help_texts(text)
    missing = sorted(field_options(config_class) - set(helps))
    assert missing == [], f"{script.name} --help does not list {missing}"
    blank = sorted(o for o, texts in helps.items() if o not in ("--help", "--config_path") and not all(texts))
    assert blank == [], f"{script.name} --help gives no meaning for {blank} (add a comment to the field)"

