"""Small helpers so every config error names its field and what was expected."""

from __future__ import annotations

from typing import Iterable


def require(condition: bool, field: str, expected: str, got: object) -> None:
    """Raise ``ValueError('<field>: expected <expected>, got <got>')`` unless ``condition``."""
    if not condition:
        raise ValueError(f"{field}: expected {expected}, got {got!r}")


def require_choice(value: object, field: str, allowed: Iterable[object]) -> None:
    allowed = tuple(allowed)
    require(value in allowed, field, f"one of {list(allowed)}", value)
