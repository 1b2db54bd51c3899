"""Labels, crops and readouts line up end to end: a model trained through the real pipeline reads a visible boundary.

The probe recordings' frames show the BPT class id of t - t* and nothing finer (``boundary_probe_frame``: its
bits as stripes of their own colours); their ``stats`` counters put the event at t*. They go
through the real pipeline (VPT mp4 + jsonl -> ``build_shards`` -> ``CropDataset`` -> ``train.py``'s strategy ->
the dev pass), and a few hundred steps must reach held-out BPT accuracy > 0.9 for every phase at chunk
position 0 and window AUROC > 0.95. With the counters one step late (the event at t* + 1 while the frames
show t*), a frame's class no longer determines its label, and the same bar is not reached: an off-by-one
anywhere between recording, event, crop, label and readout fails this test (measured once on purpose; not run
in CI, where each probe training costs about a minute).

The same recordings carry an action probe (``probe_action_band``): frame t shows a fresh random bit, line t
attacks iff it is lit, so the decision step's button is readable from its own frame and from no other. The same
training must reach held-out button accuracy > 0.95 at chunk position 0 (chance 0.5). Measured (800 steps):
1.0, with dev button loss 0.348 = ln 2 / 2 against its control 0.693 (position 1 holds the next step's fresh
bit); with the actions one step late against the frames (``action_shift=1``) 0.508, and with the dataset's
action targets read one row late (``CropDataset.action_targets``, broken on purpose once) 0.527.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_training import in_process

from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.vpt.synthetic import (
    SyntheticSpec,
    boundary_probe_frame,
    probe_action_band,
    write_synthetic_recording,
)

FRAME = 32
#: the tiny model at the probe's scale (32 px frames in 8 px patches, one frame, 2-step chunks, trained vision
#: tower); measured with constant null actions: all four phases at 1.0 from step 750 on (0.81 / 0.94 before / after
#: at step 600), window AUROC 0.97 (issue 18's notes); with the action probe's attacks: all four at 1.0, AUROC 0.973
PROBE_OVERRIDES = {"max_steps": 800, "global_batch_size": 16, "per_device_batch_size": 16, "save_interval": 0,
                   "log_interval": 100, "dev_examples": 256, "dev_interval": 0, "optimizer.lr": 3e-3,
                   "optimizer.warmup_ratio": 0.02, "model.backbone.image_size": FRAME, "model.backbone.patch_size": 8,
                   "model.freeze_vision": "false", "model.num_frames": 1, "model.chunk_len": 2,
                   "model.inference_chunk_len": 2, "data.drop_null_actions": "false"}


def probe_shards(root: Path, name: str, episodes: int, seed: int, event_shift: int, action_shift: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    rec = root / f"{name}_recordings"
    for i in range(episodes):
        t_star = int(rng.integers(45, 70))
        write_synthetic_recording(rec, SyntheticSpec(
            f"v7/probe{name}-s{seed}x{i}-20220105-0900{i:02d}", num_lines=110, seed=seed * 1000 + i, null_every=0,
            increments={"minecraft.mine_block:minecraft.oak_log": [t_star + event_shift]}, probe_t_star=t_star,
            probe_action_shift=action_shift))
    out = root / f"{name}_shards"
    build_shards(BuildShardsConfig(input=str(rec), output=str(out), tasks=["mine:oak_log"], dev_fraction=0.0,
                                   test_fraction=0.0, frame_size=FRAME, crop=CropConfig(pre_event=40, post_buffer=10)),
                 progress=False)
    return out


def train_on_probe(tmp_path: Path, event_shift: int, action_shift: int = 0) -> dict:
    """The last dev record of a probe training whose counters put the event ``event_shift`` steps after the frames'
    and whose line t attacks iff the band of frame t - ``action_shift`` is lit."""
    train = probe_shards(tmp_path, "train", 24, seed=1, event_shift=event_shift, action_shift=action_shift)
    dev = probe_shards(tmp_path, "dev", 6, seed=2, event_shift=event_shift, action_shift=action_shift)
    in_process(train, tmp_path / "run", dev_shards=dev, **PROBE_OVERRIDES)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    return [r for r in rows if "dev_loss" in r][-1]


def reads_the_boundary(dev: dict) -> bool:
    phases = [dev[f"dev_bpt_acc_pos0_{p}"] for p in ("before", "hit", "after", "ow")]
    return all(a is not None and a > 0.9 for a in phases) and dev["dev_window_auroc"] > 0.95


def reads_the_action(dev: dict) -> bool:
    """The decision step's button read from its frame (chance 0.5: a fresh random bit per step)."""
    return dev["dev_button_acc_pos0"] > 0.95


def test_the_probe_frame_shows_the_class_and_nothing_finer():
    frames = {d: boundary_probe_frame(50 + d, 50, 20) for d in range(-25, 26)}
    assert np.array_equal(frames[-1], frames[0]) and np.array_equal(frames[0], frames[1])      # Hit: |d| <= 1
    assert np.array_equal(frames[2], frames[3]) and not np.array_equal(frames[3], frames[4])    # After[1], After[2]
    assert not np.array_equal(frames[-2], frames[2])                                              # Before vs After
    assert np.array_equal(frames[20], frames[-25])                                                # out of window


def test_the_action_band_shows_this_steps_bit_only_on_a_probe_frame(tmp_path):
    lit = probe_action_band(boundary_probe_frame(50, 50, 20), 1)
    assert (lit[: lit.shape[0] // 4] == 255).all() and not (lit[lit.shape[0] // 4:] == 255).all()
    assert np.array_equal(probe_action_band(boundary_probe_frame(50, 50, 20), 0), boundary_probe_frame(50, 50, 20))
    with pytest.raises(ValueError, match="probe_action_shift needs probe_t_star"):
        write_synthetic_recording(tmp_path, SyntheticSpec("x", probe_action_shift=0))


def test_a_model_trained_through_the_pipeline_reads_a_visible_boundary(tmp_path, one_torch_thread):
    """Broken on purpose once (issue 18's notes): with ``event_shift=1`` the same training ends at before / after
    accuracy 0.49 / 0.45 at step 600 (0.81 / 0.94 unshifted) and this test fails."""
    dev = train_on_probe(tmp_path, event_shift=0)
    assert reads_the_boundary(dev), {k: v for k, v in dev.items() if "pos0_" in k or "auroc" in k}
    assert reads_the_action(dev), {k: v for k, v in dev.items() if "button" in k}
