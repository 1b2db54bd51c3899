"""jsonl -> env actions, with VPT's loader fixes; all times stay 0-based jsonl line indices.

Fixes (VPT ``data_loader.py``): "attack stuck" (a recording that starts with attack newly pressed
has the button stripped until it is pressed again), hotbar changes by scroll wheel or number key
set ``hotbar.{n+1}``, camera = [dy, dx] * 0.15 deg as floats (upstream truncates to ints).
Null actions (nothing pressed, no camera motion) are flagged, never dropped here: dropping is a
later, configurable choice that cannot shift event times.

Values are checked where they are read, and a bad one is a ``RecordingError`` naming file:line:
mouse ``dx``/``dy``/``x``/``y`` must be finite numbers (json's ``NaN``/``Infinity`` and strings are
refused), ``hotbar`` an integer 0..8, ``stats`` counters non-negative integers. Finite but huge
camera motion is *kept* and clamped by the mu-law quantiser to its outermost bin (+-camera_maxval,
10 deg per step by default), as VPT's ``ActionTransformer`` does.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.data.vpt.errors import RecordingError
from prismatic_cab.data.vpt.keys import CAMERA_DEGREES_PER_COUNT, KEYBOARD_TO_ENV, MOUSE_BUTTON_TO_ENV

_COL = {k: i for i, k in enumerate(ENV_BUTTON_KEYS)}
_REQUIRED = ("mouse", "keyboard", "hotbar", "isGuiOpen", "stats")


def read_jsonl(path: str | Path) -> list[dict]:
    """All lines of a recording's jsonl; a malformed or incomplete line is an error naming the line."""
    path = Path(path)
    try:
        raw = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise RecordingError(path, f"cannot read jsonl ({err})") from err
    lines = []
    for i, text in enumerate(raw.splitlines()):
        if not text.strip():
            continue
        try:
            step = json.loads(text)
        except json.JSONDecodeError as err:
            raise RecordingError(path, f"malformed json ({err.msg})", line=i) from err
        if not isinstance(step, dict):
            raise RecordingError(path, "expected a json object", line=i)
        missing = [k for k in _REQUIRED if k not in step]
        if missing:
            raise RecordingError(path, f"missing field(s) {missing}", line=i)
        lines.append(step)
    if not lines:
        raise RecordingError(path, "empty jsonl")
    return lines


@dataclass
class RecordingActions:
    """Per-line env actions of one recording (N = number of jsonl lines)."""

    keys: np.ndarray         # int64 (N, 20) in ENV_BUTTON_KEYS order
    camera: np.ndarray       # float64 (N, 2) [pitch, yaw] degrees
    is_null: np.ndarray      # bool (N,)
    gui_open: np.ndarray     # bool (N,)
    cursor_xy: np.ndarray    # float64 (N, 2) mouse.x, mouse.y in recorder screen pixels

    def __len__(self) -> int:
        return len(self.keys)


def _number(container: dict, key: str, where: str, path, line: int) -> float:
    """``container[key]`` (0 when absent) as a finite float, or a ``RecordingError`` naming the field."""
    value = container.get(key, 0.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RecordingError(path, f"{where}.{key} must be a finite number, got {value!r}", line=line)
    return float(value)


def _count(value: object, key: str, path, line: int) -> int:
    """A cumulative stats counter: a non-negative integer (an integral float is accepted)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value != int(value) or value < 0:
        raise RecordingError(path, f"stats[{key!r}] must be a non-negative integer, got {value!r}", line=line)
    return int(value)


def jsonl_to_actions(lines: list[dict], path: str | Path = "<jsonl>") -> RecordingActions:
    n = len(lines)
    keys = np.zeros((n, len(ENV_BUTTON_KEYS)), dtype=np.int64)
    camera = np.zeros((n, 2), dtype=np.float64)
    gui = np.zeros(n, dtype=bool)
    cursor = np.zeros((n, 2), dtype=np.float64)
    attack_stuck = False
    last_hotbar = 0
    for i, step in enumerate(lines):
        try:
            mouse, keyboard = step["mouse"], step["keyboard"]
            buttons = list(mouse.get("buttons", []))
            new_buttons = list(mouse.get("newButtons", []))
            if i == 0:
                attack_stuck = new_buttons == [0]
            elif attack_stuck and 0 in new_buttons:
                attack_stuck = False
            if attack_stuck:
                buttons = [b for b in buttons if b != 0]
            for name in keyboard.get("keys", []):
                if name in KEYBOARD_TO_ENV:
                    keys[i, _COL[KEYBOARD_TO_ENV[name]]] = 1
            for b in buttons:
                if b in MOUSE_BUTTON_TO_ENV:
                    keys[i, _COL[MOUSE_BUTTON_TO_ENV[b]]] = 1
            hotbar = step["hotbar"]
            if isinstance(hotbar, bool) or not isinstance(hotbar, int) or not 0 <= hotbar <= 8:
                raise RecordingError(path, f"hotbar must be an integer 0..8, got {hotbar!r}", line=i)
            if hotbar != last_hotbar:  # number key or scroll wheel: select the slot the game shows
                keys[i, _COL[f"hotbar.{hotbar + 1}"]] = 1
            last_hotbar = hotbar
            camera[i] = (_number(mouse, "dy", "mouse", path, i) * CAMERA_DEGREES_PER_COUNT,
                         _number(mouse, "dx", "mouse", path, i) * CAMERA_DEGREES_PER_COUNT)
            gui[i] = bool(step["isGuiOpen"])
            cursor[i] = (_number(mouse, "x", "mouse", path, i), _number(mouse, "y", "mouse", path, i))
        except RecordingError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError) as err:
            raise RecordingError(path, f"bad action fields ({err!r})", line=i) from err
    is_null = (keys.sum(1) == 0) & np.all(camera == 0.0, axis=1)
    return RecordingActions(keys, camera, is_null, gui, cursor)


def stat_series(lines: list[dict], stat_key: str, path: str | Path = "<jsonl>") -> np.ndarray:
    """Cumulative counter ``stat_key`` per line (absent = 0, as the recorder logs non-zero keys only)."""
    out = np.zeros(len(lines), dtype=np.int64)
    for i, step in enumerate(lines):
        stats = step["stats"]
        if not isinstance(stats, dict):
            raise RecordingError(path, "stats must be an object", line=i)
        out[i] = _count(stats.get(stat_key, 0), stat_key, path, i)
    return out
