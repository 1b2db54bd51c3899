"""Checksum manifest of a checkpoint folder: every file's size and SHA-256, verified before it is read.

Why: 8 bytes of 0xFF written into a ``.distcp`` file became NaN weights that resume and export both
accepted. Each rank hashes the files it has just written (its ``__<rank>_*.distcp`` shards and
``rng-rank<rank>.pt``; rank 0 also ``.metadata`` and ``train_state.json``), so the work is spread
like the save itself; rank 0 writes ``checksums.json`` before ``COMPLETE``. Verification splits
the files round-robin over the ranks that resume (all files when one process exports).

SHA-256 from ``hashlib`` (OpenSSL): no extra dependency, and on CPUs with SHA extensions (SHA-NI:
recent Xeons and EPYCs, this lab's CPU) 2.2x faster than ``hashlib.blake2b`` -- measured here on a
3 GiB file, 880 vs 400 MiB per CPU-second (README, "What is refused and why"). Folders and files are
``Location``s (a local path or an fsspec URL, ``location.py``); plain ``Path``s are accepted too.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from prismatic_cab.training.location import Location

CHECKSUMS = "checksums.json"
ALGORITHM = "sha256"
_BLOCK = 8 << 20


class ChecksumError(ValueError):
    pass


def hash_file(path: Location | Path) -> str:
    h = hashlib.sha256()
    buf = bytearray(_BLOCK)
    view = memoryview(buf)
    with Location(path).open_binary() as f:
        while n := f.readinto(buf):
            h.update(view[:n])
    return h.hexdigest()


def files_written_by(folder: Location | Path, rank: int) -> list[Location]:
    """The files of a checkpoint folder that rank ``rank`` wrote (DCP names shards ``__<rank>_<i>.distcp``)."""
    folder = Location(folder)
    mine = folder.glob(f"__{rank}_*.distcp") + [folder / f"rng-rank{rank}.pt"]
    if rank == 0:
        mine += [folder / ".metadata", folder / "train_state.json"]
    return [p for p in mine if p.is_file()]


def describe(paths: list[Location | Path]) -> dict[str, dict]:
    return {p.name: {"size": Location(p).size(), ALGORITHM: hash_file(p)} for p in paths}


def write_checksums(folder: Location | Path, files: dict[str, dict]) -> None:
    (Location(folder) / CHECKSUMS).write_json({"algorithm": ALGORITHM, "files": dict(sorted(files.items()))})


def read_checksums(folder: Location | Path) -> dict[str, dict]:
    folder = Location(folder)
    path = folder / CHECKSUMS
    if not path.is_file():
        raise ChecksumError(f"{folder}: no {CHECKSUMS} (written by an older version, or not a complete checkpoint)")
    try:
        data = json.loads(path.read_text())
        files = data["files"]
        if data.get("algorithm") != ALGORITHM or not isinstance(files, dict):
            raise ValueError(f"algorithm {data.get('algorithm')!r}, expected {ALGORITHM!r}")
    except (ValueError, KeyError, TypeError) as err:
        raise ChecksumError(f"{path}: unreadable checksum manifest ({err})") from None
    return files


def verify_files(folder: Location | Path, names: list[str], files: dict[str, dict]) -> str | None:
    """First problem among ``names`` (listed in ``files``), as one line, or None if all match."""
    for name in names:
        path, want = Location(folder) / name, files[name]
        if not path.is_file():
            return f"{path}: missing (listed in {CHECKSUMS})"
        size = path.size()
        if size != want["size"]:
            return f"{path}: {size} bytes, {want['size']} when saved (truncated or replaced)"
        if hash_file(path) != want[ALGORITHM]:
            return f"{path}: content does not match {CHECKSUMS} (corrupted after it was saved)"
    return None


def verify_share(folder: Location | Path, rank: int, world_size: int) -> str | None:
    """Verify this rank's round-robin share of the folder's files (all of them with ``world_size`` 1)."""
    files = read_checksums(folder)
    names = sorted(files)
    return verify_files(folder, names[rank::world_size], files)
