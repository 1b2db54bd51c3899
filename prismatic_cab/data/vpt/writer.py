"""Writes recordings in the VPT contractor format: ``<name>.mp4`` (640x360, 20 fps, H.264) + ``<name>.jsonl``.

Used by the testbed's recorder and by tests that need real files. Env actions are turned into the
recorder's raw fields (keys as ``key.keyboard.*``, mouse counts at 0.15 deg/count, buttons and
newly pressed buttons, the selected hotbar slot), so reading them back goes through exactly the
code path real VPT data takes. Both files are written under temporary names and renamed at close.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import av
import numpy as np

from prismatic_cab.data.vpt.keys import CAMERA_DEGREES_PER_COUNT, FPS, FRAME_SIZE, KEYBOARD_TO_ENV

ENV_TO_KEYBOARD = {v: k for k, v in KEYBOARD_TO_ENV.items()}
ENV_TO_MOUSE_BUTTON = {"attack": 0, "use": 1}


class ActionLogger:
    """Turns a stream of env actions into VPT jsonl ``mouse``/``keyboard``/``hotbar`` fields."""

    def __init__(self) -> None:
        self.hotbar = 0
        self._buttons: set[int] = set()
        self._keys: set[str] = set()

    def fields(self, action: dict, cursor_xy: tuple[float, float] = (640.0, 360.0)) -> dict:
        keys = sorted(ENV_TO_KEYBOARD[k] for k, v in action.items() if k in ENV_TO_KEYBOARD and int(np.any(v)))
        buttons = sorted(b for k, b in ENV_TO_MOUSE_BUTTON.items() if int(np.any(action.get(k, 0))))
        for i in range(1, 10):
            if int(np.any(action.get(f"hotbar.{i}", 0))):
                self.hotbar = i - 1
        pitch, yaw = (float(x) for x in np.asarray(action.get("camera", (0.0, 0.0)), dtype=float))
        fields = {
            "mouse": {"x": float(cursor_xy[0]), "y": float(cursor_xy[1]),
                      "dx": yaw / CAMERA_DEGREES_PER_COUNT, "dy": pitch / CAMERA_DEGREES_PER_COUNT,
                      "scaledX": float(cursor_xy[0]) - 640.0, "scaledY": float(cursor_xy[1]) - 360.0,
                      "dwheel": 0.0, "buttons": buttons, "newButtons": sorted(set(buttons) - self._buttons)},
            "keyboard": {"keys": keys, "newKeys": sorted(set(keys) - self._keys), "chars": ""},
            "hotbar": self.hotbar,
        }
        self._buttons, self._keys = set(buttons), set(keys)
        return fields


class RecordingWriter:
    """Append frames + jsonl lines, then ``close()`` to publish ``<out_dir>/<name>.{mp4,jsonl}``."""

    def __init__(self, out_dir: str | Path, name: str, crf: int = 23, preset: str = "ultrafast",
                 gop: int = 20) -> None:
        self.mp4 = Path(out_dir) / f"{name}.mp4"
        self.jsonl = Path(out_dir) / f"{name}.jsonl"
        self.mp4.parent.mkdir(parents=True, exist_ok=True)
        self._tmp_mp4 = self.mp4.with_name(f".{self.mp4.name}.{os.getpid()}.tmp.mp4")
        self._tmp_jsonl = self.jsonl.with_name(f".{self.jsonl.name}.{os.getpid()}.tmp")
        self._container = av.open(str(self._tmp_mp4), "w", format="mp4")
        self._stream = self._container.add_stream("libx264", rate=FPS)
        self._stream.width, self._stream.height = FRAME_SIZE
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"preset": preset, "crf": str(crf), "g": str(gop)}
        self._lines = open(self._tmp_jsonl, "w", encoding="utf-8")
        self.num_frames = 0
        self.num_lines = 0

    def add_frame(self, frame: np.ndarray) -> None:
        if frame.shape != (FRAME_SIZE[1], FRAME_SIZE[0], 3) or frame.dtype != np.uint8:
            expected = (FRAME_SIZE[1], FRAME_SIZE[0], 3)
            raise ValueError(f"frames must be uint8 {expected}, got {frame.dtype} {frame.shape}")
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
            self._container.mux(packet)
        self.num_frames += 1

    def add_line(self, line: dict) -> None:
        self._lines.write(json.dumps(line, separators=(",", ":")) + "\n")
        self.num_lines += 1

    def close(self) -> tuple[Path, Path]:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._lines.close()
        os.replace(self._tmp_jsonl, self.jsonl)
        os.replace(self._tmp_mp4, self.mp4)
        return self.mp4, self.jsonl

    def abort(self) -> None:
        """Drop everything written so far (no final name ever appears)."""
        try:
            self._container.close()
        finally:
            self._lines.close()
            self._tmp_mp4.unlink(missing_ok=True)
            self._tmp_jsonl.unlink(missing_ok=True)
