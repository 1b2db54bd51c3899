"""The GUI mouse cursor sprite, drawn where VPT's loader draws it (recordings store no cursor).

One procedural 16x16 arrow with an alpha mask (our own drawing, not Minecraft's asset), shared by
the reader overlay and any renderer that wants the same look. Coordinates are recorder screen
pixels (1280x720) scaled to the frame, as in VPT: ``pos * frame_height / 720``.
"""

from __future__ import annotations

import numpy as np

from prismatic_cab.data.vpt.keys import RECORDER_SCREEN_HEIGHT


def _arrow(size: int = 16) -> tuple[np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[0:size, 0:size]
    body = (xx <= yy * 0.7) & (yy < size * 0.8) | ((xx >= 2) & (xx <= 4) & (yy >= size * 0.5) & (yy < size))
    edge = body & ~(np.roll(body, 1, 0) & np.roll(body, -1, 0) & np.roll(body, 1, 1) & np.roll(body, -1, 1))
    rgb = np.where(edge[..., None], 0, 255).astype(np.uint8) * np.ones(3, dtype=np.uint8)
    return rgb, body.astype(np.float32)


_SPRITE_RGB, _SPRITE_ALPHA = _arrow()


def draw_cursor(frame: np.ndarray, screen_x: float, screen_y: float, source_size: tuple[int, int] = (640, 360)) -> None:
    """Alpha-blend the cursor into ``frame`` (H, W, 3) in place; the frame may be resized from ``source_size``."""
    height, width = frame.shape[:2]
    sx, sy = width / source_size[0], height / source_size[1]
    scale = source_size[1] / RECORDER_SCREEN_HEIGHT
    x0, y0 = int(screen_x * scale * sx), int(screen_y * scale * sy)
    cw, ch = max(1, round(16 * sx)), max(1, round(16 * sy))
    rows = (np.arange(ch) * 16 // ch)[:, None]
    cols = (np.arange(cw) * 16 // cw)[None, :]
    rgb, alpha = _SPRITE_RGB[rows, cols], _SPRITE_ALPHA[rows, cols][..., None]
    x1, y1 = min(x0 + cw, width), min(y0 + ch, height)
    if x0 >= width or y0 >= height or x1 <= 0 or y1 <= 0:
        return
    fx0, fy0 = max(x0, 0), max(y0, 0)
    patch = frame[fy0:y1, fx0:x1].astype(np.float32)
    a = alpha[fy0 - y0 : y1 - y0, fx0 - x0 : x1 - x0]
    c = rgb[fy0 - y0 : y1 - y0, fx0 - x0 : x1 - x0]
    frame[fy0:y1, fx0:x1] = (patch * (1 - a) + c * a).astype(np.uint8)
