"""Evaluation's layers (``prismatic_cab/eval/__init__.py``): each sub-package imports only the layers before it,
the numpy core imports neither torch nor the model stack (checked in a fresh interpreter), and evaluation never
imports training."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import prismatic_cab.eval as eval_pkg

EVAL = Path(eval_pkg.__file__).parent
#: layer -> the evaluation layers it may import (itself included); order = core, exported, closed_loop, ...
LAYERS = {"core": {"core"}, "exported": {"core", "exported"}, "closed_loop": {"core", "exported", "closed_loop"},
          "detection": {"core", "exported", "closed_loop", "detection"},
          "app": {"core", "exported", "closed_loop", "detection", "app"}}
#: what the numpy core may import from the rest of the package
CORE_OUTSIDE = ("prismatic_cab.util.io", "prismatic_cab.util.ranking")


def imports_of(path: Path) -> set[str]:
    """Every absolute module a file imports, at any depth (lazy imports inside functions included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return found


def test_every_module_sits_in_a_layer():
    assert sorted(p.name for p in EVAL.glob("*.py")) == ["__init__.py"]
    assert sorted(p.name for p in EVAL.iterdir() if p.is_dir() and p.name != "__pycache__") == sorted(LAYERS)


def test_layers_import_only_the_layers_before_them():
    bad = []
    for layer, allowed in LAYERS.items():
        for path in sorted((EVAL / layer).glob("*.py")):
            for name in imports_of(path):
                parts = name.split(".")
                if name.startswith("prismatic_cab.training"):
                    bad.append(f"{layer}/{path.name} imports {name} (evaluation never imports training)")
                if parts[:2] == ["prismatic_cab", "eval"] and len(parts) > 2 and parts[2] not in allowed:
                    bad.append(f"{layer}/{path.name} imports {name}")
                if layer == "core" and parts[0] == "prismatic_cab" and len(parts) > 1 and parts[1] != "eval" \
                        and not name.startswith(CORE_OUTSIDE):
                    bad.append(f"core/{path.name} imports {name} (the core imports only numpy and util)")
                if layer == "core" and parts[0] in ("torch", "transformers", "safetensors"):
                    bad.append(f"core/{path.name} imports {name}")
    assert bad == []


def test_the_core_loads_without_torch_in_a_fresh_interpreter():
    modules = sorted(p.stem for p in (EVAL / "core").glob("*.py") if p.stem != "__init__")
    code = ("import sys, importlib\n"
            f"for m in {modules!r}: importlib.import_module('prismatic_cab.eval.core.' + m)\n"
            "heavy = sorted(k for k in sys.modules if k.split('.')[0] in ('torch', 'transformers'))\n"
            "assert not heavy, heavy\nprint(len(sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert len(modules) >= 8
