"""Atomic writes keep the old file when a write fails; rank-aware logging stays quiet off rank 0; an entry
point that started a process group ends after its exit handlers, without interpreter finalization."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import pytest

from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.util.io import atomic_write_json, atomic_write_text


def test_atomic_write_replaces_whole_files_and_leaves_no_temp(tmp_path):
    path = tmp_path / "out" / "a.json"
    atomic_write_json(path, {"x": 1})
    atomic_write_json(path, {"x": 2})
    assert path.read_text().strip().endswith("}") and '"x": 2' in path.read_text()
    assert [p.name for p in path.parent.iterdir()] == ["a.json"]


def test_failed_write_keeps_the_previous_content(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")

    class Boom:
        def encode(self, _):
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write_text(path, Boom())
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def test_overwatch_logs_on_rank_zero_only(monkeypatch, caplog):
    log = get_overwatch("test.overwatch")
    log._logger.propagate = True
    with caplog.at_level(logging.INFO, logger="test.overwatch"):
        monkeypatch.setenv("RANK", "1")
        log.info("hidden")
        log.info("shown everywhere", all_ranks=True)
        monkeypatch.setenv("RANK", "0")
        log.info("shown")
    messages = [r.getMessage() for r in caplog.records]
    assert messages == ["[rank 1] shown everywhere", "shown"]


# --- ending an entry point that started a process group (util.cli, finalize=False) -----------------------
EXIT_SCRIPT = """
import atexit, sys, threading, time
from prismatic_cab.util.cli import run_cli

class Finalized:  # a module global: only interpreter finalization destroys it
    def __del__(self):
        sys.stderr.write("finalized")

KEEP = Finalized()

def main(argv):
    atexit.register(lambda: open(argv[0], "a").write("handler ran"))
    late = lambda: (time.sleep(0.3), open(argv[0], "a").write("thread done, "))
    threading.Thread(target=late).start()   # a non-daemon thread: a normal exit waits for it
    sys.stdout.write("summary, not yet flushed")
    if argv[1] == "refuse":
        raise ValueError("bad field")
    if argv[1] == "crash":
        raise RuntimeError("boom")

run_cli(main, sys.argv[1:], finalize=False)
print("after run_cli")
"""


@pytest.mark.parametrize("case, code", [("ok", 0), ("refuse", 2), ("crash", 1)])
def test_an_entry_point_ends_after_its_exit_handlers_without_finalization(tmp_path, case, code):
    """Non-daemon threads were waited for, exit handlers ran and stdout is flushed; the interpreter is not
    finalized (``Finalized.__del__`` never runs) except after an unexpected exception, which propagates
    as usual."""
    script, marker = tmp_path / "entry.py", tmp_path / "marker.txt"
    script.write_text(EXIT_SCRIPT)
    env = {"PYTHONPATH": str(Path(__file__).parents[1]), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, str(script), str(marker), case], capture_output=True, text=True,
                          env=env, timeout=60)
    assert proc.returncode == code, proc.stderr
    assert proc.stdout == "summary, not yet flushed"  # flushed, and nothing after run_cli ran
    assert marker.read_text() == "thread done, handler ran"
    assert ("finalized" in proc.stderr) == (case == "crash")
    if case == "refuse":
        assert proc.stderr.splitlines()[0] == "error: bad field"
    if case == "crash":
        assert "RuntimeError: boom" in proc.stderr


def test_every_script_that_starts_a_process_group_ends_without_finalization():
    scripts = Path(__file__).parents[1] / "vla_scripts"
    sources = {p.name: p.read_text() for p in sorted(scripts.glob("*.py"))}
    starting = {name: src for name, src in sources.items()
                if "init_distributed(" in src or "init_process_group(" in src}
    assert set(starting) >= {"train.py", "bench_train.py", "bench_load.py", "gpu_check.py"}
    for name, src in starting.items():
        assert "run_cli(main, sys.argv[1:], finalize=False)" in src, name
