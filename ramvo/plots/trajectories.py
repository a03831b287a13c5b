"""Top views (x-z) of a ground truth and several predicted trajectories (paper Fig. 9)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np

from . import save_png

STYLES = ("-", "--", "-.", ":")


def plot_trajectories(
    gt: np.ndarray | None,
    predictions: Mapping[str, np.ndarray],
    out: str | os.PathLike[str],
    title: str = "",
) -> Path:
    """Draw ``gt [N,4,4]`` and each ``predictions[name] [N,4,4]`` seen from above (x right, z forward)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    if gt is not None:
        ax.plot(gt[:, 0, 3], gt[:, 2, 3], color="black", lw=2.0, label="ground truth")
    for i, (name, poses) in enumerate(predictions.items()):
        ax.plot(poses[:, 0, 3], poses[:, 2, 3], STYLES[i % len(STYLES)], lw=1.4, label=name)
    ref = gt if gt is not None else next(iter(predictions.values()), None)
    if ref is not None:
        ax.plot(ref[0, 0, 3], ref[0, 2, 3], "o", color="black", ms=6, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, out)
