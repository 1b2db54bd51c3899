"""Data pipeline throughput against its limits, on recordings you have (or the demo's).

    python vla_scripts/bench_data.py --recordings runs/demo/recordings [--samples 400]

Prints (last line JSON): raw mp4 decode frames/s (decode + resize, the build's limit), shard
build frames/s over the same recordings (one worker), loader samples/s with 0, 1 and 2 workers,
and raw decoding of the stored JPEG frames (the loader's limit, F frames per sample).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from prismatic_cab.conf.bench import BenchDataConfig
from prismatic_cab.conf.data import BuildShardsConfig
from prismatic_cab.conf.experiment import parse_cli
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset, load_manifest
from prismatic_cab.data.loader import ShardLoader
from prismatic_cab.data.preprocess import FramePreprocessing
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.shards.format import decode_jpeg
from prismatic_cab.data.vpt.video import decode_frames
from prismatic_cab.models.text import ByteTokenizer
from prismatic_cab.util.cli import run_cli


def main(argv: Sequence[str]) -> dict:
    args = parse_cli(BenchDataConfig, argv)
    root = Path(args.recordings)
    videos = sorted(root.rglob("*.mp4"))
    start = time.perf_counter()
    frames = sum(len(decode_frames(v, FramePreprocessing(224))) for v in videos)
    decode_fps = frames / (time.perf_counter() - start)
    result = {"raw_decode_frames_per_s": round(decode_fps, 1), "videos": len(videos)}
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        build_shards(BuildShardsConfig(input=str(root), output=out, workers=1, dev_fraction=0, test_fraction=0),
                     progress=False)
        seconds = time.perf_counter() - start
        result["build_frames_per_s_decoded"] = round(frames / seconds, 1)
        manifest = load_manifest(out)
        stored = sum(s["segments"] for s in manifest["shards"])
        ds = CropDataset(out, "train", ByteTokenizer(), 4, 6, 20, 48, 224)
        result["stored_segments"], result["examples"] = stored, len(ds)
        n = min(args.samples, len(ds))
        start = time.perf_counter()
        for i in range(n):  # the loader's limit: decode the F stored JPEGs of each sample
            seg, t = ds.examples[i]
            meta, s = ds.segments[seg]["meta"], ds.segments[seg]
            offsets = meta["frame_offsets"]
            for k in range(4):
                line = max(meta["start"], int(t) - k) - meta["start"]
                decode_jpeg(ds._read(s, "frames.jpgs", offsets[line], offsets[line + 1]))
        result["raw_jpeg_samples_per_s"] = round(n / (time.perf_counter() - start), 1)
        for workers in (0, 1, 2):
            loader = ShardLoader(ds, Collator(0), args.batch_size, args.batch_size, seed=0, num_workers=workers)
            loader.next_microbatch()  # start-up excluded
            steps = max(1, n // args.batch_size)
            start = time.perf_counter()
            for _ in range(steps):
                loader.next_microbatch()
            result[f"loader_samples_per_s_workers_{workers}"] = round(steps * args.batch_size /
                                                                     (time.perf_counter() - start), 1)
            loader.close()
    for key, value in result.items():
        print(f"{key:<36} {value}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    run_cli(main, sys.argv[1:])
