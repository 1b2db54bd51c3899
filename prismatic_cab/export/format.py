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
