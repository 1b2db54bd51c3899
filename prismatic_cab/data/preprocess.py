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

The ``fovea`` layout (a flag; ``full`` is the default and every build before layouts existed) spends
the same square input differently: its top half is the whole view, its bottom half a crop at up to the
source's own resolution around where the agent points -- the crosshair, or the cursor while a GUI is
open -- because "is the target reached?" (the cow under the crosshair, the cursor on the slot) is a few
pixels of a 640 px picture that a 224 px resize averages away.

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

from prismatic_cab.conf.data import FRAME_LAYOUTS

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


def yuv420_to_rgb(yuv: np.ndarray, reformatter: VideoReformatter | None = None) -> np.ndarray:
    """yuv420p array -> RGB at the source's own size (no resize)."""
    frame = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
    return (reformatter or VideoReformatter()).reformat(frame, format="rgb24").to_ndarray()


def resize_rgb(rgb: np.ndarray, width: int, height: int, reformatter: VideoReformatter | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (height, width, 3), resized by swscale (a no-op at the same size)."""
    if rgb.shape[:2] == (height, width):
        return rgb
    frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
    return (reformatter or VideoReformatter()).reformat(frame, width=width, height=height,
                                                        format="rgb24").to_ndarray()


def pointing_position(gui_open: bool, cursor_xy, source_size: tuple[int, int]) -> tuple[float, float]:
    """Where the agent points, in source pixels: the cursor while a GUI is open, else the crosshair (the centre)."""
    if not gui_open:
        return source_size[0] / 2, source_size[1] / 2
    from prismatic_cab.data.vpt.keys import RECORDER_SCREEN_HEIGHT  # vpt imports this module: no cycle at import

    scale = source_size[1] / RECORDER_SCREEN_HEIGHT
    return float(cursor_xy[0]) * scale, float(cursor_xy[1]) * scale


def fovea_box(centre: tuple[float, float], width: int, height: int,
              source_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of a width x height box centred on ``centre``, shifted to lie inside the source."""
    if width > source_size[0] or height > source_size[1]:
        raise ValueError(f"fovea of {width}x{height} source pixels does not fit a {source_size[0]}x{source_size[1]} "
                         "picture")
    x0 = min(max(int(round(centre[0] - width / 2)), 0), source_size[0] - width)
    y0 = min(max(int(round(centre[1] - height / 2)), 0), source_size[1] - height)
    return x0, y0, x0 + width, y0 + height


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
    frame_layout: str = "full"           # one of FRAME_LAYOUTS
    fovea_source_width: int = 224        # fovea layout: source pixels across its crop (224 at 224 px = 1:1)
    swscale: SwscaleContexts = field(default_factory=SwscaleContexts, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.frame_size, int) and self.frame_size >= 8):
            raise ValueError(f"frame_size: expected an integer >= 8, got {self.frame_size!r}")
        if self.jpeg_quality is not None and not 1 <= int(self.jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality: expected 1..100 or None, got {self.jpeg_quality!r}")
        if self.frame_layout not in FRAME_LAYOUTS:
            raise ValueError(f"frame_layout: expected one of {FRAME_LAYOUTS}, got {self.frame_layout!r}")
        if not (isinstance(self.fovea_source_width, int) and 8 <= self.fovea_source_width <= SOURCE_SIZE[0]):
            raise ValueError(f"fovea_source_width: expected an integer in 8..{SOURCE_SIZE[0]}, "
                             f"got {self.fovea_source_width!r}")

    @classmethod
    def from_manifest(cls, manifest: dict, source: str = "manifest.json") -> FramePreprocessing:
        """The settings a shard folder was built with (``manifest["build"]``)."""
        build = manifest.get("build")
        if not isinstance(build, dict) or "frame_size" not in build or "jpeg_quality" not in build:
            raise ValueError(f"{source}: build.frame_size / build.jpeg_quality missing")
        return cls.from_json({**build, "jpeg_quality": int(build["jpeg_quality"])}, f"{source}: build")

    @classmethod
    def from_json(cls, block: dict, source: str) -> FramePreprocessing:
        """Inverse of ``to_json``. A block without ``frame_layout`` was written before layouts existed, when every
        frame was the ``full`` layout -- so that is what its absence means (not a guess)."""
        layout = block.get("frame_layout", "full")
        if layout != "full" and "fovea_source_width" not in block:
            raise ValueError(f"{source}: frame_layout {layout!r} without fovea_source_width")
        try:
            return cls(int(block["frame_size"]), block["jpeg_quality"], layout,
                       int(block.get("fovea_source_width", cls.fovea_source_width)))
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{source}: bad frame preprocessing block {block!r} ({err})") from err

    def to_json(self) -> dict:
        """The full layout writes only size and quality: byte-identical to builds and exports made before layouts
        existed, so those resume and load unchanged; another layout adds its own settings."""
        block = {"frame_size": self.frame_size, "jpeg_quality": self.jpeg_quality}
        if self.frame_layout != "full":
            block.update(frame_layout=self.frame_layout, fovea_source_width=self.fovea_source_width)
        return block

    def from_yuv(self, yuv: np.ndarray, gui_open: bool = False, cursor_xy=(0.0, 0.0),
                 source_size: tuple[int, int] = SOURCE_SIZE) -> np.ndarray:
        if self.frame_layout == "fovea":
            image = self._fovea_image(yuv, gui_open, cursor_xy)
        else:
            image = yuv420_to_model_rgb(yuv, self.frame_size, self.swscale.get("to_model_rgb"))
            overlay_cursor(image, gui_open, cursor_xy, source_size)
        return image if self.jpeg_quality is None else jpeg_roundtrip(image, int(self.jpeg_quality))

    def _fovea_image(self, yuv: np.ndarray, gui_open: bool, cursor_xy) -> np.ndarray:
        """Top half: the whole view; bottom half: the crop around the pointing position (cursor drawn in both)."""
        source = yuv420_to_rgb(yuv, self.swscale.get("to_source_rgb"))
        size = (source.shape[1], source.shape[0])
        overlay_cursor(source, gui_open, cursor_xy, size)
        view_height = self.frame_size // 2
        fovea_height = self.frame_size - view_height
        box_height = max(1, round(self.fovea_source_width * fovea_height / self.frame_size))
        x0, y0, x1, y1 = fovea_box(pointing_position(gui_open, cursor_xy, size), self.fovea_source_width,
                                   box_height, size)
        view = resize_rgb(source, self.frame_size, view_height, self.swscale.get("fovea_view"))
        fovea = resize_rgb(np.ascontiguousarray(source[y0:y1, x0:x1]), self.frame_size, fovea_height,
                           self.swscale.get("fovea_crop"))
        return np.concatenate([view, fovea], axis=0)

    def from_render(self, rgb: np.ndarray, gui_open: bool = False, cursor_xy=(0.0, 0.0)) -> np.ndarray:
        """A live environment frame (no cursor drawn by the renderer) -> the model's input."""
        yuv = rgb_to_yuv420(rgb, self.swscale.get("to_yuv420"))
        return self.from_yuv(yuv, gui_open, cursor_xy, (rgb.shape[1], rgb.shape[0]))
