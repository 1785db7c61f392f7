"""Field bounds of the configuration dataclasses, checked by the loader (field ``metadata``)."""

from __future__ import annotations

import dataclasses
from typing import Any


def positive() -> Any:
    """A dataclass field whose value must be greater than zero."""
    return dataclasses.field(metadata={"above": 0})


def at_least(minimum: float) -> Any:
    """A dataclass field whose value must be at least ``minimum``."""
    return dataclasses.field(metadata={"min": minimum})


def between(minimum: float, maximum: float) -> Any:
    """A dataclass field whose value must lie in ``[minimum, maximum]``."""
    return dataclasses.field(metadata={"min": minimum, "max": maximum})


def above(minimum: float, at_most: float | None = None) -> Any:
    """A dataclass field whose value must be greater than ``minimum`` (and at most ``at_most``)."""
    bounds: dict[str, float] = {"above": minimum}
    if at_most is not None:
        bounds["max"] = at_most
    return dataclasses.field(metadata=bounds)
