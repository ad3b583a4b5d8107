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


def did_you_mean(word: str, choices, prefix: str = "") -> str:
    """`` (did you mean 'PREFIXname'?)`` for the closest of ``choices`` to a mistyped ``word``
    (:func:`difflib.get_close_matches`, cutoff 0.6), or "" when none is close."""
    import difflib

    close = difflib.get_close_matches(word, sorted(choices), n=1, cutoff=0.6)
    return f" (did you mean '{prefix}{close[0]}'?)" if close else ""
