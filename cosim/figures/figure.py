"""What a figure-drawing function hands back: one drawn figure, its files and its caption.

Kept apart from :mod:`cosim.figures` (which draws them all) so that the modules drawing single figures
can build one without importing the package that imports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Figure:
    """One drawn figure: file stem, the paper's figure it reproduces, caption and the written files."""
    stem: str
    paper: str                     # 'Fig. 6', ... or 'new'
    caption: str
    paths: list[Path] = field(default_factory=list)
