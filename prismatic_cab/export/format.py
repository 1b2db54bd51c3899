"""The export format's identity and its content hash, shared by the exporter and the loader.

Kept apart from ``exporter`` so that loading an export (all evaluation does) never imports the
training code the exporter needs to read checkpoints.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

EXPORT_FORMAT = "prismatic_cab.export/1"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def first_difference(a: object, b: object, prefix: str, names: tuple[str, str]) -> str | None:
    """The first field where two json trees differ, as ``'<field> is A in <names[0]>, B in <names[1]>'``."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            diff = first_difference(a.get(key), b.get(key), f"{prefix}.{key}", names)
            if diff:
                return diff
        return None
    return None if a == b else f"{prefix} is {a!r} in {names[0]}, {b!r} in {names[1]}"
