"""mp4 decoding with PyAV: frames resized to the model's size, GUI cursor overlaid as VPT does.

The resize and the overlay are ``prismatic_cab.data.preprocess``'s, the one path that evaluation
uses for live frames too.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import av
import numpy as np

from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.vpt.errors import RecordingError


def count_frames(path: str | Path) -> int:
    """Video frames in an mp4 by demuxing packets (no decoding)."""
    try:
        with av.open(str(path)) as container:
            return sum(1 for p in container.demux(video=0) if p.size)
    except (av.error.FFmpegError, OSError) as err:
        raise RecordingError(path, f"unreadable video ({err})") from err


def decode_frames(path: str | Path, preprocessing: FramePreprocessing, limit: int | None = None,
                  gui_open: np.ndarray | None = None, cursor_xy: np.ndarray | None = None) -> np.ndarray:
    """uint8 (N, size, size, 3) frames through ``preprocessing`` without its JPEG round trip (the builder encodes
    the JPEGs itself, bank scoring applies the round trip); with ``gui_open``/``cursor_xy`` the cursor is drawn on
    GUI frames."""
    frames = []
    prep = replace(preprocessing, jpeg_quality=None)
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            source = (stream.codec_context.width, stream.codec_context.height)
            for frame in container.decode(stream):
                i = len(frames)
                gui = gui_open is not None and i < len(gui_open) and bool(gui_open[i])
                yuv = frame.to_ndarray(format="yuv420p")
                frames.append(prep.from_yuv(yuv, gui, cursor_xy[i] if gui else (0.0, 0.0), source))
                if limit is not None and len(frames) >= limit:
                    break
    except (av.error.FFmpegError, OSError) as err:
        raise RecordingError(path, f"corrupt video after {len(frames)} frames ({err})") from err
    if not frames:
        raise RecordingError(path, "video has no frames")
    return np.stack(frames)
