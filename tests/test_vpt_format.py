"""Reading the VPT contractor format: round trip through the writer, loader quirks, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.vpt import RecordingError, count_frames, decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording
from prismatic_cab.data.vpt.writer import ActionLogger

COL = {k: i for i, k in enumerate(ENV_BUTTON_KEYS)}


def line(keys=(), buttons=(), new_buttons=(), dx=0.0, dy=0.0, hotbar=0, gui=False, stats=None):
    return {"mouse": {"x": 640.0, "y": 360.0, "dx": dx, "dy": dy, "buttons": list(buttons),
                      "newButtons": list(new_buttons), "dwheel": 0.0},
            "keyboard": {"keys": list(keys), "newKeys": [], "chars": ""}, "hotbar": hotbar, "isGuiOpen": gui,
            "stats": stats or {}}


def test_keys_buttons_and_float_camera():
    acts = jsonl_to_actions([line(keys=["key.keyboard.w", "key.keyboard.left.shift", "key.keyboard.escape"],
                                  buttons=[1, 2], dx=1.0, dy=-3.0)])
    assert acts.keys[0, COL["forward"]] == acts.keys[0, COL["sneak"]] == acts.keys[0, COL["use"]] == 1
    assert acts.keys[0].sum() == 3  # ESC and pickItem have no env slot
    np.testing.assert_allclose(acts.camera[0], [-0.45, 0.15])  # [dy, dx] * 0.15, not truncated to ints
    assert not acts.is_null[0]


def test_attack_stuck_is_stripped_until_pressed_again():
    lines = [line(buttons=[0], new_buttons=[0]), line(buttons=[0]), line(buttons=[]),
             line(buttons=[0], new_buttons=[0]), line(buttons=[0])]
    attack = jsonl_to_actions(lines).keys[:, COL["attack"]]
    assert attack.tolist() == [0, 0, 0, 1, 1]
    normal = jsonl_to_actions([line(buttons=[0], new_buttons=[0, 1]), line(buttons=[0])]).keys[:, COL["attack"]]
    assert normal.tolist() == [1, 1]


def test_hotbar_change_by_scroll_wheel_selects_the_slot():
    lines = [line(hotbar=0), line(hotbar=3), line(hotbar=3), line(hotbar=2, keys=["key.keyboard.3"])]
    keys = jsonl_to_actions(lines).keys
    assert keys[1, COL["hotbar.4"]] == 1 and keys[1].sum() == 1
    assert keys[2].sum() == 0
    assert keys[3, COL["hotbar.3"]] == 1


def test_null_actions_are_flagged():
    acts = jsonl_to_actions([line(), line(dx=1.0), line(keys=["key.keyboard.space"])])
    assert acts.is_null.tolist() == [True, False, False]


def test_writer_round_trip_and_frame_counts(tmp_path):
    spec = SyntheticSpec("v7/bob-s1-20220101-120000", num_lines=30, extra_frame=True, gui_lines=(10, 20), seed=3)
    mp4, jsonl = write_synthetic_recording(tmp_path, spec)
    lines = read_jsonl(jsonl)
    assert len(lines) == 30 and count_frames(mp4) == 31
    frames = decode_frames(mp4, FramePreprocessing(224))
    assert frames.shape == (31, 224, 224, 3) and frames.dtype == np.uint8
    # the env actions the writer logged come back through the VPT reader
    logger = ActionLogger()
    idle = {k: 0 for k in ENV_BUTTON_KEYS}
    action = idle | {"forward": 1, "attack": 1, "hotbar.5": 1, "camera": np.array([0.45, -1.5])}
    back = jsonl_to_actions([{**logger.fields(a), "isGuiOpen": False, "stats": {}} for a in (idle, action)])
    assert back.keys[1, COL["forward"]] == back.keys[1, COL["attack"]] == back.keys[1, COL["hotbar.5"]] == 1
    assert back.keys[1].sum() == 3 and back.is_null[0]
    np.testing.assert_allclose(back.camera[1], [0.45, -1.5])


def test_gui_cursor_is_drawn_on_gui_frames_only(tmp_path):
    spec = SyntheticSpec("rec", num_lines=4, gui_lines=(2, 4), null_every=1)
    mp4, jsonl = write_synthetic_recording(tmp_path, spec)
    acts = jsonl_to_actions(read_jsonl(jsonl))
    plain = decode_frames(mp4, FramePreprocessing(224))
    drawn = decode_frames(mp4, FramePreprocessing(224), gui_open=acts.gui_open, cursor_xy=acts.cursor_xy)
    assert np.array_equal(plain[:2], drawn[:2])
    diff = np.abs(plain[2:].astype(int) - drawn[2:].astype(int)).sum(-1)
    ys, xs = np.nonzero(diff[0])
    # cursor at mouse (402, 300) screen px -> (201, 150) in 640x360 -> (70, 93) in 224x224
    assert ys.size and abs(xs.min() - 70) <= 1 and abs(ys.min() - 93) <= 1


@pytest.mark.parametrize("content, message", [
    ('{"mouse": {}, "keyboard": {}, "hotbar": 0, "isGuiOpen": false, "stats": {}}\n{"mouse": ', ":2: malformed json"),
    ('{"mouse": {}, "keyboard": {}, "hotbar": 0, "isGuiOpen": false}\n', ":1: missing field(s) ['stats']"),
    ("", "empty jsonl"),
    ('[1, 2]\n', ":1: expected a json object"),
])
def test_bad_jsonl_names_file_and_line(tmp_path, content, message):
    path = tmp_path / "rec.jsonl"
    path.write_text(content)
    with pytest.raises(RecordingError) as err:
        read_jsonl(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_bad_action_fields_name_the_line(tmp_path):
    bad = line(hotbar=12)
    with pytest.raises(RecordingError, match=r"rec.jsonl:2: hotbar"):
        jsonl_to_actions([line(), bad], tmp_path / "rec.jsonl")
    with pytest.raises(RecordingError, match=r":1: mouse\.dx must be a finite number, got .left."):
        jsonl_to_actions([{**line(), "mouse": {"dx": "left"}}], tmp_path / "rec.jsonl")


def test_corrupt_video_is_an_error_naming_the_file(tmp_path):
    mp4, _ = write_synthetic_recording(tmp_path, SyntheticSpec("rec", num_lines=40))
    data = mp4.read_bytes()
    mp4.write_bytes(data[: len(data) // 3])
    with pytest.raises(RecordingError, match="rec.mp4"):  # mp4 loses its index when cut short
        count_frames(mp4)
    (tmp_path / "junk.mp4").write_bytes(b"not a video at all" * 10)
    with pytest.raises(RecordingError, match="junk.mp4"):
        count_frames(tmp_path / "junk.mp4")


def test_jsonl_is_plain_json_lines(tmp_path):
    spec = SyntheticSpec("rec", num_lines=5, increments={"minecraft.mine_block:minecraft.dirt": [2]})
    _, jsonl = write_synthetic_recording(tmp_path, spec)
    rows = [json.loads(x) for x in jsonl.read_text().splitlines()]
    assert [r["stats"].get("minecraft.mine_block:minecraft.dirt", 0) for r in rows] == [0, 0, 1, 1, 1]
    assert all(set(r) >= {"mouse", "keyboard", "hotbar", "isGuiOpen", "inventory", "stats", "tick"} for r in rows)
