"""Evaluation figures: top view of a trajectory and KITTI error per segment length.

Figures are drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas
(no display, no pyplot global state) and saved as PNG atomically.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..fileio import atomic_path
from ..metrics import KittiOdometryResult
from . import figure_format

logger = logging.getLogger(__name__)

__all__ = ["plot_top_view", "plot_segment_errors", "save_figure"]

GT_COLOR = "#222222"
PRED_COLOR = "#d62728"
T_COLOR = "#1f77b4"
R_COLOR = "#ff7f0e"


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` atomically (PNG unless the suffix names another format); return the path."""
    FigureCanvasAgg(fig)
    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=figure_format(target), dpi=dpi, bbox_inches="tight")
    logger.debug("wrote %s", target)
    return target


def plot_top_view(
    gt: np.ndarray,
    pred: np.ndarray,
    path: str | os.PathLike[str],
    title: str = "",
    pred_label: str = "prediction",
) -> Path:
    """Top view (x right, z forward) of poses ``gt [N, 4, 4]`` and ``pred [M, 4, 4]``.

    Equal axis scale; the common start is marked with a square, the ends with
    circles.
    """
    g = np.asarray(gt)[:, :3, 3]
    p = np.asarray(pred)[:, :3, 3]
    fig = Figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(g[:, 0], g[:, 2], color=GT_COLOR, lw=1.6, label="ground truth")
    ax.plot(p[:, 0], p[:, 2], color=PRED_COLOR, lw=1.3, label=pred_label)
    ax.plot(g[0, 0], g[0, 2], "s", color="black", ms=8, label="start", zorder=5)
    ax.plot(g[-1, 0], g[-1, 2], "o", color=GT_COLOR, ms=5, zorder=5)
    ax.plot(p[-1, 0], p[-1, 2], "o", color=PRED_COLOR, ms=5, zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=9)
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def plot_segment_errors(
    result: KittiOdometryResult,
    path: str | os.PathLike[str],
    title: str = "",
) -> Path:
    """KITTI errors against segment length: t_rel (%) and r_rel (deg/100 m), two panels."""
    fig = Figure(figsize=(9.0, 3.6))
    ax_t = fig.add_subplot(1, 2, 1)
    ax_r = fig.add_subplot(1, 2, 2)
    rows = [e for e in result.per_length if e.n_segments > 0]
    for ax, key, color, label in (
        (ax_t, "t_rel", T_COLOR, "translation error [%]"),
        (ax_r, "r_rel", R_COLOR, "rotation error [deg/100 m]"),
    ):
        ax.set_xlabel("segment length [m]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if rows:
            x = [e.length for e in rows]
            y = [getattr(e, key) for e in rows]
            ax.plot(x, y, "o-", color=color, lw=1.5, ms=5)
            ax.set_xticks(x)
            ax.set_ylim(bottom=0, top=max(y) * 1.15 if max(y) > 0 else 1.0)
        else:
            lengths = [e.length for e in result.per_length]
            ax.set_xlim(min(lengths) - 50, max(lengths) + 50)
            ax.set_xticks(lengths)
            ax.set_ylim(0, 1)
            ax.set_yticklabels([])
            ax.text(0.5, 0.5, f"no segment:\npath is only {result.gt_length:.1f} m long",
                    ha="center", va="center", transform=ax.transAxes)
    ax_t.set_title(f"t_rel = {result.t_rel:.2f} %" if result.t_rel is not None else "t_rel undefined")
    ax_r.set_title(f"r_rel = {result.r_rel:.2f} deg/100 m" if result.r_rel is not None else "r_rel undefined")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
