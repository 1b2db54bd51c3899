"""One frame preprocessing for training and evaluation: 640x360 picture -> the model's uint8 input.

The top complaint about VLA stacks is preprocessing that differs between training and evaluation,
so there is exactly one path, used by the shard builder (frames decoded from mp4) and by the
evaluation (frames decoded from a bank's mp4, or rendered live by an environment):

1. the picture as planar YUV 4:2:0 -- what H.264 stores. A live RGB render is converted with the
   same swscale conversion the recorder's encoder applies, so a live frame and the same frame read
   back from a lossless recording are bit-identical from here on (tested);
2. resize to ``frame_size`` x ``frame_size`` RGB from that YUV array (never from a decoder frame
   carrying colour metadata: swscale would then convert differently);
3. the GUI cursor drawn where VPT's loader draws it (recordings carry no cursor);
4. a JPEG round trip at the shards' quality -- training reads JPEG-decoded frames, so evaluation
   does too (``FramePreprocessing.jpeg_quality``; ``None`` skips it, for the builder, which encodes
   the JPEG itself).

A ``FramePreprocessing`` keeps its swscale contexts between frames (``SwscaleContexts``): building a
context per frame, as ``VideoFrame.reformat`` does, was most of the closed loop's preprocessing time,
and a kept context converts bit-identically (tested).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import av
import numpy as np
from av.video.reformatter import VideoReformatter

#: The recorder's frame size (VPT: 640x360), the source of every picture.
SOURCE_SIZE: tuple[int, int] = (640, 360)


class SwscaleContexts:
    """The swscale contexts of one preprocessing, kept between frames, one set per thread.

    A context is not thread-safe (hence per thread: bank scoring decodes in a worker thread) and
    is not pickled (a spawned worker builds its own). swscale rebuilds a kept context by itself
    when a frame's size or format changes.
    """

    def __init__(self) -> None:
        self._local = threading.local()

    def __getstate__(self) -> dict:
        return {}

    def __setstate__(self, state: dict) -> None:
        self.__init__()

    def get(self, purpose: str) -> VideoReformatter:
        kept = self._local.__dict__.setdefault("kept", {})
        if purpose not in kept:
            kept[purpose] = VideoReformatter()
        return kept[purpose]


def rgb_to_yuv420(rgb: np.ndarray, reformatter: VideoReformatter | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> the (1.5 H, W) yuv420p array an H.264 recorder would store."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected a uint8 (H, W, 3) RGB frame, got {rgb.dtype} {rgb.shape}")
    frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
    return (reformatter or VideoReformatter()).reformat(frame, format="yuv420p").to_ndarray()


def yuv420_to_model_rgb(yuv: np.ndarray, frame_size: int, reformatter: VideoReformatter | None = None) -> np.ndarray:
    """yuv420p array -> (frame_size, frame_size, 3) uint8 RGB, resized by swscale."""
    frame = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
    return (reformatter or VideoReformatter()).reformat(frame, width=frame_size, height=frame_size,
                                                        format="rgb24").to_ndarray()


def overlay_cursor(image: np.ndarray, gui_open: bool, cursor_xy, source_size: tuple[int, int] = SOURCE_SIZE) -> None:
    """Draw the GUI cursor in place when a GUI is open (cursor in recorder screen pixels, 1280x720)."""
    if gui_open:
        from prismatic_cab.data.vpt.cursor import draw_cursor  # vpt imports this module: no cycle at import

        draw_cursor(image, float(cursor_xy[0]), float(cursor_xy[1]), source_size)


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode and decode once, exactly as the shards store frames and the dataset reads them."""
    from prismatic_cab.data.shards.format import decode_jpeg, encode_jpegs

    blob, _ = encode_jpegs(image[None], quality)
    return decode_jpeg(blob)


@dataclass(frozen=True)
class FramePreprocessing:
    """Settings of the one preprocessing path; training's come from its shard manifest."""

    frame_size: int = 224
    jpeg_quality: int | None = 90
    swscale: SwscaleContexts = field(default_factory=SwscaleContexts, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.frame_size, int) and self.frame_size >= 8):
            raise ValueError(f"frame_size: expected an integer >= 8, got {self.frame_size!r}")
        if self.jpeg_quality is not None and not 1 <= int(self.jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality: expected 1..100 or None, got {self.jpeg_quality!r}")

    @classmethod
    def from_manifest(cls, manifest: dict, source: str = "manifest.json") -> FramePreprocessing:
        """The settings a shard folder was built with (``manifest["build"]``)."""
        build = manifest.get("build")
        if not isinstance(build, dict) or "frame_size" not in build or "jpeg_quality" not in build:
            raise ValueError(f"{source}: build.frame_size / build.jpeg_quality missing")
        return cls(int(build["frame_size"]), int(build["jpeg_quality"]))

    def to_json(self) -> dict:
        return {"frame_size": self.frame_size, "jpeg_quality": self.jpeg_quality}

    def from_yuv(self, yuv: np.ndarray, gui_open: bool = False, cursor_xy=(0.0, 0.0),
                 source_size: tuple[int, int] = SOURCE_SIZE) -> np.ndarray:
        image = yuv420_to_model_rgb(yuv, self.frame_size, self.swscale.get("to_model_rgb"))
        overlay_cursor(image, gui_open, cursor_xy, source_size)
        return image if self.jpeg_quality is None else jpeg_roundtrip(image, int(self.jpeg_quality))

    def from_render(self, rgb: np.ndarray, gui_open: bool = False, cursor_xy=(0.0, 0.0)) -> np.ndarray:
        """A live environment frame (no cursor drawn by the renderer) -> the model's input."""
        yuv = rgb_to_yuv420(rgb, self.swscale.get("to_yuv420"))
        return self.from_yuv(yuv, gui_open, cursor_xy, (rgb.shape[1], rgb.shape[0]))
