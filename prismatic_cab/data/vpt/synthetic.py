"""Small synthetic recordings in the exact VPT format, with known events and the format's quirks.

For tests that need the format's quirks on demand (the demo records real testbed episodes). Frames
are cheap procedural images (a horizon and a block that move with the camera, a grey panel while
a GUI is open); actions are random but human-ish; counters are cumulative, may start non-zero
and increase at known lines. Optional quirks: attack stuck from line 0, a scroll-wheel hotbar
change, and one trailing extra video frame (n_mp4 = n_json + 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS
from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.data.vpt.keys import FRAME_SIZE
from prismatic_cab.data.vpt.writer import ActionLogger, RecordingWriter


@dataclass
class SyntheticSpec:
    name: str
    num_lines: int = 120
    increments: dict[str, list[int]] = field(default_factory=dict)   # stat key -> lines where it increases
    start_values: dict[str, int] = field(default_factory=dict)       # stat key -> counter on line 0
    gui_lines: tuple[int, int] | None = None                         # [lo, hi) with the inventory open
    attack_stuck: bool = False
    scroll_hotbar_at: int | None = None                              # hotbar changes without a key press
    extra_frame: bool = False
    null_every: int = 5                                              # every k-th line is a null action
    seed: int = 0
    # a boundary probe: frames show the BPT class id (window ``probe_window``) of t - ``probe_t_star`` and nothing
    # finer (``boundary_probe_frame``); None = the procedural scene above
    probe_t_star: int | None = None
    probe_window: int = 20
    # an action probe on top (needs ``probe_t_star``): frame t also shows a random bit r_t as a white band
    # (``probe_action_band``) and line t attacks iff r_{t - shift}; None = the probe's constant null actions
    probe_action_shift: int | None = None


def _frame(yaw: float, pitch: float, gui: bool, t: int) -> np.ndarray:
    w, h = FRAME_SIZE
    img = np.empty((h, w, 3), dtype=np.uint8)
    horizon = int(np.clip(h / 2 + pitch * 4, 0, h))
    img[:horizon] = (120, 170, 235)
    img[horizon:] = (70, 140, 60)
    x = int((w / 2 - yaw * 6) % w)
    img[max(horizon - 60, 0):horizon, max(x - 30, 0):x + 30] = (110, 80, 50)
    img[h - 24:, :, :] = (t * 3) % 256  # a HUD strip that changes every frame
    if gui:
        img[60:300, 160:480] = (198, 198, 198)
    return img


#: one colour per bit of the probe's class id (stripe k of the frame is lit in colour k iff bit k is set)
PROBE_BIT_COLOURS = ((230, 40, 40), (40, 230, 40), (40, 40, 230), (230, 230, 40), (40, 230, 230), (230, 40, 230))


def boundary_probe_frame(t: int, t_star: int, window: int) -> np.ndarray:
    """A frame that shows the BPT class id y of d = t - t* exactly and nothing finer: its bits as lit stripes.

    Why nothing finer: a pipeline that shifts labels against frames by one step (a crop, a t*, a readout
    index off by one) then gives frames whose class no longer determines the label (a Before/After bin is
    two steps wide, Hit three), so held-out BPT accuracy by class cannot reach 1 -- an exact d drawn in the
    frame would let a model learn any consistent shift. Why bits in colours of their own: the mean of the
    patch embeddings is linear in the bits, so even a small random-init model reads the class in few steps."""
    vocab = BPTVocab(window)
    y = int(vocab.labels(np.array(t - t_star)))
    bits = max(1, int(vocab.size - 1).bit_length())
    if bits > len(PROBE_BIT_COLOURS):
        raise ValueError(f"probe_window {window}: {vocab.size} classes need more than {len(PROBE_BIT_COLOURS)} bits")
    w, h = FRAME_SIZE
    img = np.zeros((h, w, 3), dtype=np.uint8)
    edges = np.linspace(0, w, bits + 1).astype(int)
    for k in range(bits):
        if (y >> k) & 1:
            img[:, edges[k]:edges[k + 1]] = PROBE_BIT_COLOURS[k]
    return img


def probe_action_band(img: np.ndarray, bit: int) -> np.ndarray:
    """The action probe's marker: the top quarter of the frame white iff ``bit`` (the BPT stripes stay below).

    Why a fresh random bit per step: the action at t is then visible in frame t and in no other frame, so a
    pipeline that pairs a frame with the action of another step (an off-by-one between video, jsonl, crop and
    chunk) leaves the action unpredictable -- a consistent shift of a deterministic pattern would be learnable.
    """
    if bit:
        img[: img.shape[0] // 4] = 255
    return img


def write_synthetic_recording(out_dir: str | Path, spec: SyntheticSpec) -> tuple[Path, Path]:
    rng = np.random.default_rng(spec.seed)
    if spec.probe_action_shift is not None and spec.probe_t_star is None:
        raise ValueError(f"{spec.name}: probe_action_shift needs probe_t_star (the action band is drawn on the "
                         "probe frame)")
    action_bits = np.random.default_rng([spec.seed, 0xAC7]).integers(0, 2, spec.num_lines)   # own stream
    action_bits[0] = 0   # an attack held from line 0 reads as the format's stuck-attack quirk (jsonl.py)
    writer = RecordingWriter(out_dir, spec.name)
    logger = ActionLogger()
    counters = dict(spec.start_values)
    for k in spec.increments:
        counters.setdefault(k, 0)
    yaw = pitch = 0.0
    frame = None
    for t in range(spec.num_lines):
        gui = spec.gui_lines is not None and spec.gui_lines[0] <= t < spec.gui_lines[1]
        action = {k: 0 for k in ENV_BUTTON_KEYS}
        camera = (0.0, 0.0)
        if spec.null_every and t % spec.null_every != spec.null_every - 1:
            for key in ("forward", "attack", "jump", "left"):
                action[key] = int(rng.random() < 0.3)
            camera = (round(float(rng.normal(0, 1.5)) / 0.15) * 0.15, round(float(rng.normal(0, 3)) / 0.15) * 0.15)
        if spec.attack_stuck and t == 0:
            action["attack"] = 1
        shift = spec.probe_action_shift
        if shift is not None and 0 <= t - shift < spec.num_lines:
            action["attack"] = int(action_bits[t - shift])
        action["camera"] = camera
        fields = logger.fields(action, cursor_xy=(400.0 + t, 300.0))
        if spec.scroll_hotbar_at == t:
            fields["hotbar"] = logger.hotbar = (logger.hotbar + 1) % 9
            fields["mouse"]["dwheel"] = -1.0
        frame = _frame(yaw, pitch, gui, t) if spec.probe_t_star is None else \
            boundary_probe_frame(t, spec.probe_t_star, spec.probe_window)
        if spec.probe_action_shift is not None:
            frame = probe_action_band(frame, int(action_bits[t]))
        writer.add_frame(frame)
        for key, lines in spec.increments.items():
            counters[key] += lines.count(t)
        writer.add_line({**fields, "isGuiOpen": gui, "isGuiInventory": gui, "yaw": yaw, "pitch": pitch,
                         "tick": t, "milli": 50 * t, "serverTick": t, "serverTickDurationMs": 1.0,
                         "inventory": [], "xpos": 0.0, "ypos": 64.0, "zpos": 0.0,
                         "stats": {k: v for k, v in counters.items() if v}})
        yaw, pitch = yaw + camera[1], float(np.clip(pitch + camera[0], -90, 90))
    if spec.extra_frame and frame is not None:
        writer.add_frame(frame)
    return writer.close()
