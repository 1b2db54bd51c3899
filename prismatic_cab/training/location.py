"""Where a run dir (or a file in it) lives: ``prismatic_cab.util.location``, re-exported under its old name.

Why here too: the checkpointer, metrics log, checksums and exporter import ``Location`` from this
module. It moved to ``util`` so that evaluation can lock its output folders with the same
lock/lease (``util/folder_lock.py``) without importing training code.
"""

from __future__ import annotations

from prismatic_cab.util.location import READ_ONLY_PROTOCOLS, Location, LocationError

__all__ = ["READ_ONLY_PROTOCOLS", "Location", "LocationError"]
