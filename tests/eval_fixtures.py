"""Test-side builders for evaluation: tiny exports written from seeded random policies (no training), and
``evaluate.py`` run in this process as its ``__main__`` runs it.

An export made here goes through ``prismatic_cab.export.exporter.write_export``, the same writer the
checkpoint exporter uses, so evaluation tests load real export folders.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch

from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.export.exporter import trainable_state, write_export
from prismatic_cab.models import get_policy
from prismatic_cab.util.cli import run_cli

EVALUATE_SCRIPT = Path(__file__).resolve().parents[1] / "vla_scripts" / "evaluate.py"


def load_evaluate_script():
    """``vla_scripts/evaluate.py`` as a module (its ``main``), without a subprocess."""
    spec = importlib.util.spec_from_file_location("evaluate_script", EVALUATE_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_evaluate(evaluate, capsys, *args) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``evaluate.py ARGS`` run as its ``__main__`` does (``run_cli``)."""
    capsys.readouterr()
    try:
        run_cli(evaluate.main, [str(a) for a in args])
        code = 0
    except SystemExit as err:
        code = err.code
    out, err = capsys.readouterr()
    return code, out, err


def make_export(out: Path, cfg, seed: int = 0, jpeg_quality: int | None = 90) -> Path:
    """A tiny random policy of model config ``cfg`` written as an export folder."""
    torch.manual_seed(seed)
    policy = get_policy(cfg)
    with torch.no_grad():  # random heads that differ per seed, so posteriors are not uniform
        for name, p in policy.named_parameters():
            if p.requires_grad and p.dim() == 2:
                p.normal_(0.0, 0.2, generator=torch.Generator().manual_seed(seed * 7919 + len(name)))
    prep = FramePreprocessing(policy.vlm.config.vision_config.image_size, jpeg_quality)
    write_export(policy, trainable_state(policy), prep, out, {"source": f"random tiny policy, seed {seed}"})
    return Path(out)


def fill_disk_after(monkeypatch, lines: int = 5) -> None:
    """Every recording writer hits a full disk at its ``lines``-th line, and its own cleanup fails again (as a real
    full disk does: the container and log flush on abort); ``monkeypatch.undo()`` frees the disk."""
    import errno

    from prismatic_cab.data.vpt import writer as writer_module
    add_line = writer_module.RecordingWriter.add_line

    def full_after(self, line):
        if self.num_lines == lines:
            raise OSError(errno.ENOSPC, "No space left on device")
        add_line(self, line)

    def abort_fails_too(self):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(writer_module.RecordingWriter, "add_line", full_after)
    monkeypatch.setattr(writer_module.RecordingWriter, "abort", abort_fails_too)
