"""E2 results folders keyed by everything that changes a result (issue 20, cases 1, 6 and the E2 writer's full disk).

Why these checks: a rerun with ``--horizon 40`` into a folder of 60-step episodes stepped nothing and
reported the old episodes as the new result; a new task with a new horizon mixed both in one folder.
Each keyed setting is changed in turn: the rerun must be refused in one line naming the file, the
line, the setting and ``--overwrite true``, and leave the folder byte-identical; the same settings
resume (nothing stepped) and a new task with them is added; ``overwrite`` starts afresh, and a
refused overwrite leaves the old results. Everything runs in this process on one tiny export with
8-step episodes (cheap), calling ``run_e2`` as ``evaluate.py --mode e2`` does.
"""

from __future__ import annotations

import errno
import json
import shutil

import pytest
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.eval.closed_loop import e2 as e2_module
from prismatic_cab.eval.closed_loop.e2 import EPISODES_FILE, REFERENCE_FILE, run_e2
from prismatic_cab.eval.core.calibration_file import CalibrationEntry, CalibrationFile
from prismatic_cab.eval.core.switching import SwitchRule
from prismatic_cab.util import io as io_module

pytestmark = pytest.mark.usefixtures("one_torch_thread")

BASE = {"switching": ["fs", "cd"], "tasks": ["mine:dirt"], "episodes_per_task": 1, "horizon": 8,
        "videos_per_task": 0, "seed": 0, "greedy": False, "greedy_actions": False, "stride": 4, "batch_size": 8,
        "readout": "full", "control": "learned", "expert_noise": 0.0, "env": "testbed"}


def _calibration(path, theta: float):
    cal = CalibrationFile()
    cal.add(CalibrationEntry(method="cab/full", rule=SwitchRule("full", theta, 4), head="bpt", K=20, readout="full"))
    return str(cal.save(path))


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2keys")
    export = make_export(root / "cab", tiny_config("how-on"), seed=0)
    cal = _calibration(root / "cal.json", 1e9)
    folder = root / "base"
    run_e2([str(export)], folder, calibration=cal, **BASE)
    return root, export, cal, folder


def snapshot(folder) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def folder(setup, tmp_path):
    """A copy of the base run's results folder (fs + cd, one 8-step episode each)."""
    dst = tmp_path / "e2"
    shutil.copytree(setup[3], dst)
    return dst


def _refused(setup, folder, match: str, exports=None, **change) -> str:
    root, export, cal, _ = setup
    before = snapshot(folder)
    kw = {**BASE, "calibration": cal, **change}
    with pytest.raises(ValueError) as err:
        run_e2(exports or [str(export)], folder, **kw)
    msg = str(err.value)
    assert "\n" not in msg and match in msg, msg
    assert snapshot(folder) == before   # refused before anything was written
    return msg


def test_the_issues_example_a_rerun_with_another_horizon_is_refused_not_reused(setup, folder):
    msg = _refused(setup, folder, "was run with horizon 8, this run has 4", horizon=4)
    assert msg.startswith(f"{folder / EPISODES_FILE}:1: episode 'cab|fs|mine:dirt|0000'") and "--overwrite true" in msg


@pytest.mark.parametrize("change, setting", [
    ({"seed": 7}, "seed 0, this run has 7"),
    ({"greedy": True}, "greedy False, this run has True"),
    ({"greedy_actions": True}, "greedy_actions False, this run has True"),
    ({"stride": 2}, "stride 4, this run has 2"),
    ({"batch_size": 2}, "batch_size 8, this run has 2"),
    ({"env": "minestudio"}, "env 'testbed', this run has 'minestudio'"),
    ({"readout": "before"}, "readout 'full', this run has 'before'"),
])
def test_each_keyed_setting_changed_alone_is_refused_naming_it(setup, folder, change, setting):
    msg = _refused(setup, folder, setting, **change)
    assert "--overwrite true" in msg and str(folder) in msg


def test_another_calibration_export_config_or_control_is_refused(setup, folder, tmp_path):
    root, export, _, _ = setup
    other = _calibration(tmp_path / "other.json", 1e8)   # same method, K and head: only its bytes differ
    _refused(setup, folder, "was run with calibration_sha256 ", calibration=other)
    # the same weights with another config.json (the frozen base, the preprocessing): its manifest says so
    twin = tmp_path / "cab"
    shutil.copytree(export, twin)
    manifest = json.loads((twin / "manifest.json").read_text())
    (twin / "manifest.json").write_text(json.dumps({**manifest, "config_sha256": "0" * 64}))
    _refused(setup, folder, "was run with export_config_sha256 ", exports=[str(twin)])
    retrained = make_export(tmp_path / "retrained" / "cab", tiny_config("how-on"), seed=1)
    _refused(setup, folder, "episodes of 'cab' were run with other weights", exports=[str(retrained)])
    _refused(setup, folder, "holds episodes under learned control, this run is scripted", control="scripted",
             switching=["fs"])


def test_the_same_settings_resume_and_a_new_task_is_added_never_mixed(setup, folder, monkeypatch):
    _, export, cal, _ = setup
    ran, real = [], e2_module.run_episodes

    def spy(policy, todo, *a, **k):
        ran.append([s.key for s in todo])
        return real(policy, todo, *a, **k)

    monkeypatch.setattr(e2_module, "run_episodes", spy)
    old = (folder / EPISODES_FILE).read_bytes()
    records, _ = run_e2([str(export)], folder, calibration=cal, **BASE)
    assert ran == [[], []] and len(records) == 2   # resumed: nothing stepped
    assert {r["settings"]["horizon"] for r in records} == {8}
    ran.clear()
    records, _ = run_e2([str(export)], folder, calibration=cal, **{**BASE, "tasks": ["mine:dirt", "mine:sand"]})
    assert ran == [["cab|fs|mine:sand|0000"], ["cab|cd|mine:sand|0000"]]   # only the new task runs
    assert (folder / EPISODES_FILE).read_bytes().startswith(old) and len(records) == 4
    fs = next(r for r in records if r["switching"] == "fs")
    assert fs["settings"]["calibration_sha256"] is None and fs["settings"]["readout"] is None  # FS reads no rule
    cd = next(r for r in records if r["switching"] == "cd")
    assert cd["settings"]["calibration_sha256"] is not None and cd["settings"]["readout"] == "full"
    # an FS-only run with another calibration mixes nothing (FS episodes read no rule): resumed
    ran.clear()
    run_e2([str(export)], folder, calibration=None, **{**BASE, "switching": ["fs"]})
    assert ran == [[]]
    # a new task with another horizon would mix 8- and 4-step episodes: refused
    _refused(setup, folder, "was run with horizon 8, this run has 4", tasks=["craft:oak_planks"], horizon=4)


def test_overwrite_starts_afresh_and_a_refused_overwrite_keeps_the_old_results(setup, folder):
    _, export, cal, _ = setup
    (folder / "results.json").write_text("{}\n")
    before = snapshot(folder)
    empty = CalibrationFile().save(folder.parent / "empty.json")   # no rule for cab/full: refused after the start
    with pytest.raises(ValueError, match="has no rule for method 'cab/full'"):
        run_e2([str(export)], folder, **{**BASE, "calibration": str(empty), "horizon": 4, "overwrite": True})
    assert snapshot(folder) == before
    records, _ = run_e2([str(export)], folder, **{**BASE, "calibration": cal, "horizon": 4, "overwrite": True})
    assert [r["settings"]["horizon"] for r in records] == [4, 4] and [r["length"] for r in records] == [4, 4]
    lines = (folder / EPISODES_FILE).read_text().splitlines()
    assert len(lines) == 2 and not (folder / "results.json").exists() and not (folder / e2_module.OVERWRITTEN).exists()


def test_a_line_without_key_or_settings_or_twice_is_refused_naming_file_and_line(setup, folder):
    path = folder / EPISODES_FILE
    first, second = path.read_text().splitlines(keepends=True)
    record = json.loads(second)
    for lines, match in (
        ([first, json.dumps({k: v for k, v in record.items() if k != "key"}) + "\n"], f"{path}:2: not an E2 record "
                                                                                      "(no 'key' field"),
        ([first, json.dumps({**record, "settings": {"horizon": 8}}) + "\n"], f"{path}:2: the record's settings have "
                                                                               "no 'export_sha256'"),
        ([first, first], f"{path}:2: episode 'cab|fs|mine:dirt|0000' is already on line 1"),
    ):
        path.write_text("".join(lines))
        msg = _refused(setup, folder, match)
        assert "--overwrite true" in msg
    path.write_text(first + second)
    ref = folder / REFERENCE_FILE
    assert not ref.exists()   # single tasks have no references; a composite run has them (test_eval_scripted)


def test_a_full_disk_while_appending_is_one_line_and_leaves_no_half_record(setup, tmp_path, monkeypatch):
    _, export, cal, _ = setup
    out = tmp_path / "e2"
    run_e2([str(export)], out, calibration=cal, **{**BASE, "switching": ["fs"]})
    before = snapshot(out)

    def no_space(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(io_module, "_write_all", no_space)
    tasks = ["mine:dirt", "mine:sand", "craft:oak_planks"]   # two new episodes, stepped together, both recording
    with pytest.raises(ValueError) as err:
        run_e2([str(export)], out, calibration=cal, **{**BASE, "switching": ["fs"], "videos_per_task": 1,
                                                       "tasks": tasks})
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{out / EPISODES_FILE} could not be written: no space left on the "
                                              f"disk of {out} (") and " MB free)" in msg, msg
    after = snapshot(out)
    assert after[EPISODES_FILE] == before[EPISODES_FILE]   # no half line appended
    assert not [name for name in after if ".tmp" in name]   # the other episode's unpublished video was dropped
    monkeypatch.undo()
    records, _ = run_e2([str(export)], out, calibration=cal, **{**BASE, "switching": ["fs"], "tasks": tasks})
    assert len(records) == 3   # the rerun resumes


def test_scripted_control_keys_the_expert_noise(setup, tmp_path):
    _, export, _, _ = setup
    kw = {**BASE, "calibration": None, "switching": ["fs"], "control": "scripted"}
    out = tmp_path / "scripted"
    (record,), _ = run_e2([str(export)], out, **kw)
    assert record["settings"]["expert_noise"] == 0.0
    before = snapshot(out)
    with pytest.raises(ValueError, match=r"was run with expert_noise 0\.0, this run has 0\.1; .*--overwrite true"):
        run_e2([str(export)], out, **{**kw, "expert_noise": 0.1})
    assert snapshot(out) == before


def test_a_calibration_without_the_second_exports_rule_is_refused_before_any_episode(setup, tmp_path):
    """CD over two exports whose calibration holds only the first one's rule: one line, and no episode of the
    first export is written (every rule is checked before the first episode runs)."""
    root, export, cal, _ = setup
    other = make_export(root / "binary", tiny_config("binary"), seed=1)
    out = tmp_path / "two"
    out.mkdir()
    with pytest.raises(ValueError) as err:
        run_e2([str(export), str(other)], out, calibration=cal, **BASE)
    assert "\n" not in str(err.value) and "no rule for method 'binary'" in str(err.value), str(err.value)
    assert not (out / EPISODES_FILE).exists() and not (out / REFERENCE_FILE).exists()
