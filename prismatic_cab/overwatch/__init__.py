"""Rank-aware logging."""

from prismatic_cab.overwatch.overwatch import Overwatch, get_overwatch

__all__ = ["Overwatch", "get_overwatch"]
