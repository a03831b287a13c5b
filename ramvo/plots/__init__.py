"""Figures (matplotlib, Agg backend); each module draws one family of plots."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def save_png(fig: Any, out: str | os.PathLike[str]) -> Path:
    """Write a pyplot figure as PNG atomically (temp file + rename), close it, return the path."""
    import matplotlib.pyplot as plt

    from ..fileio import atomic_path

    target = Path(out)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return target
