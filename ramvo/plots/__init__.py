"""Figures (matplotlib, Agg backend); each module draws one family of plots."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..fileio import atomic_path

FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg", ".jpg": "jpg", ".jpeg": "jpg"}
"""File suffixes written in their own format; any other name gets PNG."""


def figure_format(path: str | os.PathLike[str]) -> str:
    """The matplotlib format for ``path``: from its suffix (:data:`FORMATS`), else "png"."""
    return FORMATS.get(Path(path).suffix.lower(), "png")


def save_png(fig: Any, out: str | os.PathLike[str]) -> Path:
    """Write a pyplot figure atomically (temp file + rename), close it, return the path.

    PNG unless the name ends in .pdf, .svg or .jpg (:func:`figure_format`)."""
    import matplotlib.pyplot as plt

    target = Path(out)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=figure_format(target))
    plt.close(fig)
    return target
