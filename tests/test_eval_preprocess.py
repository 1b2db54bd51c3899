"""Evaluation sees frames exactly as training did: one preprocessing path for live renders and recordings."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.data.preprocess import FramePreprocessing, rgb_to_yuv420
from prismatic_cab.data.vpt.video import decode_frames
from prismatic_cab.data.vpt.writer import RecordingWriter
from prismatic_cab.eval.closed_loop.envs import TestbedEnv
from prismatic_cab.sim.experts import make_expert


def _episode(steps: int = 40):
    """Live frames + GUI/cursor state of a crafting episode (the GUI opens, so the cursor is drawn)."""
    env = TestbedEnv(("craft:crafting_table",))
    frame = env.reset(11)
    expert = make_expert(env.env, seed=11)
    frames = []
    for _ in range(steps):
        frames.append(frame)
        frame = env.step(expert())
    assert any(f.gui_open for f in frames), "the episode must show a GUI so the cursor path is exercised"
    return frames


def _record(tmp_path, frames, crf: int):
    writer = RecordingWriter(tmp_path, f"ep-crf{crf}", crf=crf)
    for f in frames:
        writer.add_frame(f.rgb)
        writer.add_line({})
    mp4, _ = writer.close()
    return mp4


@pytest.mark.parametrize("layout", ["full", "fovea"])
def test_live_frame_and_lossless_recording_give_identical_model_input(tmp_path, layout):
    frames = _episode()
    mp4 = _record(tmp_path, frames, crf=0)  # lossless H.264: any difference would be the preprocessing's
    gui = np.array([f.gui_open for f in frames])
    cursor = np.array([f.cursor_xy for f in frames])
    prep = FramePreprocessing(224, jpeg_quality=90, frame_layout=layout)
    recorded = decode_frames(mp4, prep, gui_open=gui, cursor_xy=cursor)
    from prismatic_cab.data.preprocess import jpeg_roundtrip

    recorded = np.stack([jpeg_roundtrip(x, 90) for x in recorded])
    live = np.stack([prep.from_render(f.rgb, f.gui_open, f.cursor_xy) for f in frames])
    assert recorded.shape == live.shape == (len(frames), 224, 224, 3)
    assert np.array_equal(recorded, live)
    # the cursor is really drawn on GUI frames (same frame without the overlay differs)
    i = int(np.argmax(gui))
    bare = prep.from_render(frames[i].rgb, False, frames[i].cursor_xy)
    assert not np.array_equal(bare, live[i])


def test_lossy_recording_stays_close_and_yuv_path_is_the_encoders(tmp_path):
    frames = _episode(20)
    mp4 = _record(tmp_path, frames, crf=23)
    prep = FramePreprocessing(224, jpeg_quality=None)
    recorded = decode_frames(mp4, FramePreprocessing(224))
    live = np.stack([prep.from_render(f.rgb) for f in frames])
    assert np.abs(recorded.astype(int) - live).mean() < 3.0  # only the codec's loss remains
    # rgb -> yuv420p is what the recorder's encoder stores (lossless mode decodes to the same planes)
    import av

    lossless = _record(tmp_path, frames, crf=0)
    with av.open(str(lossless)) as c:
        planes = [fr.to_ndarray(format="yuv420p") for fr in c.decode(video=0)]
    assert all(np.array_equal(p, rgb_to_yuv420(f.rgb)) for p, f in zip(planes, frames))


def test_kept_swscale_contexts_convert_exactly_as_a_fresh_context_per_frame():
    """Speed must not change a pixel: the kept contexts (per preprocessing, per thread) against a context built
    for every frame, over frames of two sizes (swscale must rebuild a kept context when the size changes), from
    two threads at once, and after a pickle round trip (spawned workers get their own contexts)."""
    import pickle
    from concurrent.futures import ThreadPoolExecutor

    from prismatic_cab.data.preprocess import yuv420_to_model_rgb

    rng = np.random.default_rng(0)
    pictures = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for h, w in [(360, 640)] * 3 + [(180, 320)] * 2
                + [(360, 640)]]
    fresh = [yuv420_to_model_rgb(rgb_to_yuv420(p), 64) for p in pictures]   # no reformatter given: a new one each
    prep = FramePreprocessing(64, jpeg_quality=None)
    assert all(np.array_equal(prep.from_render(p), f) for p, f in zip(pictures, fresh))
    assert prep == FramePreprocessing(64, jpeg_quality=None) and "swscale" not in repr(prep)
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(lambda _: [prep.from_render(p) for p in pictures * 3], range(4)))
    assert all(np.array_equal(a, b) for run in runs for a, b in zip(run, fresh * 3))
    thawed = pickle.loads(pickle.dumps(prep))
    assert thawed == prep and all(np.array_equal(thawed.from_render(p), f) for p, f in zip(pictures, fresh))


def test_fovea_layout_shows_the_whole_view_above_and_the_pointed_at_pixels_below_at_source_resolution():
    """The fovea is the crosshair's box, or the cursor's while a GUI is open, kept inside the picture; at 224 px
    with a 224-pixel-wide fovea it is the source's own pixels, one for one."""
    from prismatic_cab.data.preprocess import overlay_cursor, resize_rgb, yuv420_to_rgb

    picture = np.random.default_rng(3).integers(0, 256, (360, 640, 3), dtype=np.uint8)
    prep = FramePreprocessing(224, jpeg_quality=None, frame_layout="fovea", fovea_source_width=224)
    source = yuv420_to_rgb(rgb_to_yuv420(picture))
    world = prep.from_render(picture)
    assert world.shape == (224, 224, 3)
    assert np.array_equal(world[:112], resize_rgb(source, 224, 112))
    assert np.array_equal(world[112:], source[124:236, 208:432])          # the crosshair at (320, 180)
    for cursor, (y0, x0) in (((800.0, 400.0), (144, 288)),               # recorder px -> source (400, 200)
                             ((100.0, 60.0), (0, 0)),                    # near the top-left: shifted inside
                             ((1270.0, 715.0), (248, 416))):             # near the bottom-right: shifted inside
        drawn = source.copy()
        overlay_cursor(drawn, True, cursor, (640, 360))
        gui = prep.from_render(picture, True, cursor)
        assert np.array_equal(gui[112:], drawn[y0:y0 + 112, x0:x0 + 224]), cursor
        assert np.array_equal(gui[:112], resize_rgb(drawn, 224, 112))
    wide = FramePreprocessing(112, jpeg_quality=None, frame_layout="fovea", fovea_source_width=320).from_render(picture)
    assert np.array_equal(wide[56:], resize_rgb(source[100:260, 160:480], 112, 56))


def test_preprocessing_blocks_round_trip_and_the_full_layout_writes_what_it_always_wrote():
    full = FramePreprocessing(224, 90)
    assert full.to_json() == {"frame_size": 224, "jpeg_quality": 90}   # exports / builds before layouts match
    assert FramePreprocessing.from_json(full.to_json(), "x") == full
    fovea = FramePreprocessing(112, 90, "fovea", 320)
    assert fovea.to_json() == {"frame_size": 112, "jpeg_quality": 90, "frame_layout": "fovea",
                               "fovea_source_width": 320}
    assert FramePreprocessing.from_json(fovea.to_json(), "x") == fovea and fovea != FramePreprocessing(112, 90)
    assert FramePreprocessing.from_manifest({"build": {"tasks": [], **fovea.to_json()}}) == fovea
    with pytest.raises(ValueError, match="frame_layout"):
        FramePreprocessing(224, 90, "mosaic")
    with pytest.raises(ValueError, match="cfg.json: preprocessing: frame_layout 'fovea' without fovea_source_width"):
        FramePreprocessing.from_json({"frame_size": 224, "jpeg_quality": 90, "frame_layout": "fovea"},
                                     "cfg.json: preprocessing")
