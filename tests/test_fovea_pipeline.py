"""The fovea frame layout travels from the build to evaluation: manifest -> stored frames -> export -> EvalPolicy,
and held-out curves on frames of another layout are refused (issue 18's acting flag ``frame_layout fovea``)."""

from __future__ import annotations

import numpy as np
import pytest
from test_training import in_process

from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
from prismatic_cab.data.dataset import CropDataset, load_manifest
from prismatic_cab.data.preprocess import FramePreprocessing, jpeg_roundtrip
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.vpt import decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.export.exporter import export_checkpoint
from prismatic_cab.models.text import ByteTokenizer

FOVEA = FramePreprocessing(224, 90, "fovea", 160)


@pytest.fixture(scope="module")
def fovea_shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("fovea_recordings")
    for i in range(2):
        write_synthetic_recording(root, SyntheticSpec(f"v7/fov-s{i}-20220105-09000{i}", num_lines=70, seed=200 + i,
                                                      increments={"minecraft.mine_block:minecraft.oak_log": [33 + i]}))
    out = tmp_path_factory.mktemp("fovea_shards")
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0.0,
                                   test_fraction=0.0, frame_layout="fovea", fovea_source_width=160,
                                   crop=CropConfig(pre_event=20, post_buffer=4)), progress=False)
    return root, out


def test_a_fovea_build_records_its_layout_and_stores_frames_of_that_preprocessing(fovea_shards):
    root, out = fovea_shards
    assert FramePreprocessing.from_manifest(load_manifest(out)) == FOVEA
    dataset = CropDataset(out, "train", ByteTokenizer(), 1, 6, 20, 48, 224)
    assert dataset.preprocessing == FOVEA
    s, t = (int(x) for x in dataset.examples[0])
    recording = dataset.segments[s]["meta"]["recording"]
    actions = jsonl_to_actions(read_jsonl(root / f"{recording}.jsonl"), recording)
    expected = decode_frames(root / f"{recording}.mp4", FOVEA, gui_open=actions.gui_open,
                             cursor_xy=actions.cursor_xy)[t]
    stored = dataset[0]["frames"][-1]
    assert stored.shape == (224, 224, 3)
    assert np.array_equal(stored, jpeg_roundtrip(expected, 90))         # the builder's JPEG of that picture
    full = decode_frames(root / f"{recording}.mp4", FramePreprocessing(224))[t]
    assert not np.array_equal(stored, jpeg_roundtrip(full, 90))        # not the full layout's


def test_the_export_carries_the_fovea_layout_and_dev_shards_of_another_layout_are_refused(fovea_shards, demo_shards,
                                                                                          tmp_path):
    _, out = fovea_shards
    in_process(out, tmp_path / "run", max_steps=1)
    export_checkpoint(tmp_path / "run" / "checkpoints" / "latest", tmp_path / "export")
    assert EvalPolicy.load(tmp_path / "export").preprocessing == FOVEA
    with pytest.raises(ValueError, match="held-out curves need the training preprocessing"):
        in_process(demo_shards, tmp_path / "run2", dev_shards=out, max_steps=1)
