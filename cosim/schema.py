"""Field helpers shared by every configuration dataclass: each field carries its allowed range."""

from __future__ import annotations

from dataclasses import field
from typing import Any


def spec(default: Any, lo: float | None = None, hi: float | None = None, doc: str = "",
         choices: tuple | None = None) -> Any:
    """A dataclass field with its allowed closed range [lo, hi] (or choices) and a docstring."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "doc": doc, "choices": choices})


def pair_spec(default: tuple[float, float], lo: float, hi: float, doc: str = "") -> Any:
    """A ``[min, max]`` pair field; both ends in [lo, hi] and min <= max."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "doc": doc, "pair": True})
