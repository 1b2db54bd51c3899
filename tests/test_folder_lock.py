"""One writer per evaluation output folder (issue 20, case 4): the run-dir lock, shared through ``util/folder_lock``.

Why these checks: two E2 runs into one folder both appended to ``episodes.jsonl`` (16 lines for 8
episodes) and a rerun then reported the wrong count. Another process holds the folder (as a second
``evaluate.py``/``build_bank.py`` would) and every writer -- E2, a bank build, indexing, sealing --
must be refused in one line naming the holder's pid and host, writing nothing; once the holder dies
its lock is stale and taken over. In one process the hold nests (an E2 run inside an entrypoint that
holds ``--out``). Training keeps its own lines (``RunDirError``, ``--run_dir``) from the same class.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.eval.closed_loop.e2 import run_e2
from prismatic_cab.eval.detection.bank_builder import build_bank, index_recordings, seal_bank
from prismatic_cab.training.run_dir import RunDirError, RunDirLock
from prismatic_cab.util.folder_lock import LOCK_NAME, FolderInUseError, FolderLock, hold_output_folder

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
HOLD = ("import contextlib, sys, time\n"
        "from prismatic_cab.util.folder_lock import hold_output_folder\n"
        "with contextlib.ExitStack() as stack:\n"
        "    for folder in sys.argv[1:]:\n"
        "        stack.enter_context(hold_output_folder(folder))\n"
        "    print('held', flush=True)\n"
        "    time.sleep(600)\n")

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def holder():
    procs = []

    def hold(*folders):
        proc = subprocess.Popen([sys.executable, "-c", HOLD, *map(str, folders)], stdout=subprocess.PIPE, text=True,
                                env=ENV)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    yield hold
    for proc in procs:
        proc.send_signal(signal.SIGKILL)
        proc.wait()


def _in_use(pid: int) -> str:
    return (rf"is in use by another writer \(pid {pid} on host {socket.gethostname()}, since [^)]+\); wait for it to "
            r"finish or use another --out")


def test_every_evaluation_writer_is_refused_while_another_holds_its_folder(holder, tmp_path):
    export = make_export(tmp_path / "cab", tiny_config("how-on"), seed=0)
    e2_out, bank_out, index_out = tmp_path / "e2", tmp_path / "bank", tmp_path / "index"
    kw = {"calibration": None, "switching": ["fs"], "tasks": ["mine:dirt"], "episodes_per_task": 1, "horizon": 8,
          "videos_per_task": 0}
    run_e2([str(export)], e2_out, **kw)   # a finished run: a rerun would resume it
    index_out.mkdir()
    proc = holder(e2_out, bank_out, index_out)
    before = {f: snapshot(f) for f in (e2_out, bank_out, index_out)}
    for write in (lambda: run_e2([str(export)], e2_out, **kw),
                  lambda: build_bank(bank_out, "dev", ["mine:dirt"], 1, ["expert:0.0"], horizon=8, progress=False),
                  lambda: index_recordings(index_out, "dev", ["mine:dirt"]),
                  lambda: seal_bank(index_out)):
        with pytest.raises(FolderInUseError) as err:
            write()
        assert "\n" not in str(err.value)
        assert re.search(_in_use(proc.pid), str(err.value)), str(err.value)
    assert {f: snapshot(f) for f in before} == before   # nothing written by the refused writers
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (e2_out / LOCK_NAME).read_text()   # the killed holder's record is left ...
    records, _ = run_e2([str(export)], e2_out, **kw)   # ... and its lock is stale: taken over
    assert len(records) == 1 and (e2_out / LOCK_NAME).read_text() == ""   # released on return


def test_the_hold_nests_in_one_process_and_training_keeps_its_own_words(tmp_path):
    out = tmp_path / "out"
    with hold_output_folder(out) as outer:
        with hold_output_folder(out) as inner:   # e.g. run_e2 inside an entrypoint that holds --out
            assert inner is outer and outer.held
        assert outer.held
        with pytest.raises(FolderInUseError, match="in use by another writer"):
            FolderLock(out).acquire()   # another holder (its own open file) is refused
    assert not outer.held and (out / LOCK_NAME).read_text() == ""
    with pytest.raises(ValueError, match="expected a local folder"):
        with hold_output_folder("memory://bucket/out"):
            pass
    run_dir = tmp_path / "run"
    lock = RunDirLock(run_dir).acquire()
    try:
        with pytest.raises(RunDirError, match=r"in use by another training run \(pid .*; wait for it to finish or use "
                                              r"another --run_dir$"):
            RunDirLock(run_dir).acquire()
    finally:
        lock.release()
