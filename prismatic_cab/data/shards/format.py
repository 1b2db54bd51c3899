"""The on-disk sample format: one tar sample per crop segment, frames stored once per segment.

Members (webdataset naming ``<key>.<ext>``): ``meta.json`` (recording, task, t*, stored line
range, decision range, per-frame JPEG offsets), ``frames.jpgs`` (the segment's frames as
concatenated JPEGs) and ``actions.npy`` (int64 (n, 3): button id, mouse id, null flag per line).
Each shard has an index (``<shard>.index.json``) with the byte range of every member, written
after the tar is complete, so the dataset can read any example with two seeks and the shards stay
plain webdataset tars for other tools.
"""

from __future__ import annotations

import io
import json
import os
import tarfile
from pathlib import Path

import numpy as np
from PIL import Image

from prismatic_cab.util.io import atomic_write_json

MEMBERS = ("meta.json", "frames.jpgs", "actions.npy")


def encode_jpegs(frames: np.ndarray, quality: int) -> tuple[bytes, list[int]]:
    """Concatenated JPEGs and the n+1 byte offsets that delimit them."""
    blobs, offsets = [], [0]
    for frame in frames:
        buf = io.BytesIO()
        Image.fromarray(frame).save(buf, "JPEG", quality=quality)
        blobs.append(buf.getvalue())
        offsets.append(offsets[-1] + len(blobs[-1]))
    return b"".join(blobs), offsets


def decode_jpeg(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def load_npy(data: bytes) -> np.ndarray:
    return np.load(io.BytesIO(data), allow_pickle=False)


class ShardWriter:
    """Writes ``<name>.tar`` under a temporary name; ``close()`` renames it and writes its index."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.index_path = path.with_suffix(".index.json")
        self._tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self._tar = tarfile.open(self._tmp, "w", format=tarfile.USTAR_FORMAT)
        self.samples: list[dict] = []

    def add(self, key: str, meta: dict, frames_blob: bytes, actions: np.ndarray) -> None:
        payloads = {"meta.json": json.dumps(meta, sort_keys=True).encode(), "frames.jpgs": frames_blob,
                    "actions.npy": npy_bytes(actions)}
        for ext in MEMBERS:
            info = tarfile.TarInfo(f"{key}.{ext}")
            info.size = len(payloads[ext])
            info.mtime = 0
            self._tar.addfile(info, io.BytesIO(payloads[ext]))
        self.samples.append({"key": key, "meta": meta})

    def close(self, extra: dict) -> None:
        self._tar.close()
        with tarfile.open(self._tmp, "r") as tar:  # exact data offsets, as any tar reader sees them
            offsets = {m.name: (m.offset_data, m.size) for m in tar.getmembers()}
        for sample in self.samples:
            sample["members"] = {ext: list(offsets[f"{sample['key']}.{ext}"]) for ext in MEMBERS}
        os.replace(self._tmp, self.path)
        atomic_write_json(self.index_path, {"shard": self.path.name, "samples": self.samples, **extra})

    def abort(self) -> None:
        self._tar.close()
        self._tmp.unlink(missing_ok=True)
