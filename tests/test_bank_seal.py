"""Sealed banks (issue 20, case 5) and the bank builder on a full disk (case 6).

Why these checks: copying one episode's mp4 over another's of the same length, or editing ``t_star``
or ``task`` in ``bank.json``, changed E1 silently (cab/after F1 0.667 -> 0.769). Each edit is done
here as a user would do it, on a copy of a small built bank, and reading the bank must refuse it in
one line naming the file. A hand-written ``bank.json`` loads but is read only once sealed
(``build_bank.py --seal true``). A full disk during a build is one line naming the folder and its
free space, even when the writer's cleanup fails too, and leaves no ``.tmp`` file; a rerun resumes.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest
from eval_fixtures import fill_disk_after

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.eval.detection.bank import BANK_FILE, SEAL_FIELD, Bank, BankError, read_episode
from prismatic_cab.eval.detection.bank_builder import build_bank
from prismatic_cab.util.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["mine:dirt"]
PREP, TOKENIZER = FramePreprocessing(224, None), ActionTokenizer()

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def bank_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("seal") / "bank"
    build_bank(out, "dev", TASKS, 2, ["expert:0.0"], horizon=12, progress=False)
    return out


@pytest.fixture
def bank(bank_dir, tmp_path):
    dst = tmp_path / "bank"
    shutil.copytree(bank_dir, dst)
    return dst


def _read_all(root: Path) -> None:
    b = Bank.load(root)
    for e in b.episodes:
        read_episode(b, e, PREP, TOKENIZER)


def _refused(root: Path, match: str) -> str:
    with pytest.raises(BankError) as err:
        _read_all(root)
    msg = str(err.value)
    assert "\n" not in msg and match in msg, msg
    return msg


def test_a_built_bank_is_sealed_and_reads(bank):
    data = json.loads((bank / BANK_FILE).read_text())
    assert SEAL_FIELD in data and all(set(e["files"]) == {"mp4", "jsonl"} for e in data["episodes"])
    _read_all(bank)


def test_a_swapped_or_edited_recording_is_refused_by_name(bank):
    a, b = (e.recording for e in Bank.load(bank).episodes)
    shutil.copy(bank / f"{a}.mp4", bank / f"{b}.mp4")   # one episode's video over another's of the same length
    _refused(bank, f"{bank / b}.mp4: ")   # its size or its sha256 (both episodes have 12 frames)
    (bank / f"{b}.mp4").unlink()
    _refused(bank, f"{bank / b}.mp4: missing")


def test_an_edit_of_the_same_size_is_refused_when_the_episode_is_read(bank):
    a = Bank.load(bank).episodes[0].recording
    path = bank / f"{a}.jsonl"
    data = bytearray(path.read_bytes())
    i = data.index(b'"hotbar":0') + len(b'"hotbar":')
    data[i:i + 1] = b"1"   # another hotbar slot on step 0: same size, other actions
    path.write_bytes(bytes(data))
    Bank.load(bank)   # sizes agree: loading passes ...
    _refused(bank, f"{path}: content does not match the size/sha256 {bank / BANK_FILE} sealed")  # ... reading not


@pytest.mark.parametrize("field, value", [("t_star", 3), ("task", "mine:sand")])
def test_an_edited_t_star_or_task_in_bank_json_is_refused(bank, field, value):
    path = bank / BANK_FILE
    data = json.loads(path.read_text())
    data["episodes"][0][field] = value if data["episodes"][0][field] != value else None
    path.write_text(json.dumps(data, indent=2))
    before = path.read_bytes()
    _refused(bank, f"{path}: the episode list does not match its {SEAL_FIELD}")
    assert path.read_bytes() == before


def test_a_hand_written_bank_is_read_once_sealed_with_the_cli(bank, capsys):
    path = bank / BANK_FILE
    data = json.loads(path.read_text())
    hand = {"split": "dev", "episodes": [{k: v for k, v in e.items() if k != "files"} for e in data["episodes"]]}
    path.write_text(json.dumps(hand))
    msg = _refused(bank, f"{path}: not sealed")
    assert "--seal true" in msg
    spec = importlib.util.spec_from_file_location("build_bank_script", ROOT / "vla_scripts" / "build_bank.py")
    script = sys.modules[spec.name] = importlib.util.module_from_spec(spec)   # dataclasses look their module up
    spec.loader.exec_module(script)
    run_cli(script.main, ["--out", str(bank), "--seal", "true"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["sealed"] is True
    _read_all(bank)
    assert json.loads(path.read_text())[SEAL_FIELD] == data[SEAL_FIELD]   # the same seal as the builder's


def test_a_full_disk_during_a_build_is_one_line_and_leaves_no_tmp(tmp_path, monkeypatch):
    out = tmp_path / "bank"
    fill_disk_after(monkeypatch, 5)
    with pytest.raises(ValueError) as err:
        build_bank(out, "dev", TASKS, 1, ["expert:0.0"], horizon=12, progress=False)
    msg = str(err.value)
    assert "\n" not in msg and f"no space left on the disk of {out} (" in msg and " MB free)" in msg, msg
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    assert not list(out.rglob("*.mp4")) and not (out / BANK_FILE).exists()
    monkeypatch.undo()
    build_bank(out, "dev", TASKS, 1, ["expert:0.0"], horizon=12, progress=False)   # the rerun resumes
    _read_all(out)
