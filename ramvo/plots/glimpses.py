"""Where RAM-VO looks: glimpses drawn on a frame (paper Figs. 1, 7) and the
observation heatmap over a sequence (Fig. 8)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..model.glimpse import location_to_pixels
from . import save_png

SCALE_COLOURS = ("#ff2d2d", "#ffb000", "#2dd4ff")


def _pixels(locations: np.ndarray, height: int, width: int) -> np.ndarray:
    import torch


    return location_to_pixels(torch.as_tensor(np.asarray(locations, dtype=np.float32)), height, width).numpy()


def plot_glimpses(
    frame: np.ndarray,
    locations: np.ndarray,
    out: str | os.PathLike[str],
    patch: int = 32,
    scales: int = 3,
    title: str = "",
) -> Path:
    """Draw the T glimpses of one pair on ``frame`` (``uint8 [H, W]``).

    ``locations [T, 2]`` in [-1, 1] (x, y). Each glimpse shows its three
    squares (32, 64, 128 px) and its order number; the path between glimpses
    is drawn as a thin line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    h, w = frame.shape[:2]
    px = _pixels(locations, h, w)
    fig, ax = plt.subplots(figsize=(w / 100, h / 100 + 0.4), dpi=100)
    ax.imshow(frame, cmap="gray", vmin=0, vmax=255)
    ax.plot(px[:, 0], px[:, 1], "-", color="white", lw=0.8, alpha=0.7)
    for t, (x, y) in enumerate(px):
        for s in range(scales):
            size = patch * (2**s)
            ax.add_patch(Rectangle((x - size / 2, y - size / 2), size, size, fill=False,
                                   ec=SCALE_COLOURS[s % len(SCALE_COLOURS)], lw=1.2 if s == 0 else 0.8))
        ax.text(x, y, str(t + 1), color="white", fontsize=8, ha="center", va="center",
                bbox={"boxstyle": "circle,pad=0.15", "fc": "black", "alpha": 0.6, "lw": 0})
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_axis_off()
    ax.set_title(title or f"{len(px)} glimpses ({patch}/{patch * 2}/{patch * 4} px)", fontsize=9)
    fig.tight_layout(pad=0.2)
    return save_png(fig, out)


def plot_heatmap(
    locations: np.ndarray,
    height: int,
    width: int,
    out: str | os.PathLike[str],
    background: np.ndarray | None = None,
    title: str = "",
    glimpses: int | None = None,
    skip_first: bool = True,
) -> Path:
    """Heatmap of glimpse centres over a sequence: ``locations [N, K T, 2]`` (K rollouts of
    ``glimpses`` T each; T defaults to all of them, K = 1).

    With ``skip_first`` the first glimpse of every rollout is left out (it is not
    chosen by the policy when the config's first location is random)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    locs = np.asarray(locations)
    px = _pixels(locs.reshape(-1, 2), height, width).reshape(locs.shape)
    bins = (max(1, width // 20), max(1, height // 20))
    T = glimpses or locs.shape[1]
    per_rollout = px.reshape(px.shape[0], -1, T, 2)
    keep = per_rollout[:, :, 1:] if skip_first and T > 1 else per_rollout
    policy = keep.reshape(-1, 2)
    hist, xe, ye = np.histogram2d(policy[:, 0], policy[:, 1], bins=bins, range=[[0, width], [0, height]])
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=100)
    if background is not None:
        ax.imshow(background, cmap="gray", vmin=0, vmax=255, extent=(0, width, height, 0))
    im = ax.imshow(hist.T, extent=(0, width, height, 0), cmap="inferno", alpha=0.65 if background is not None else 1.0,
                   interpolation="bilinear")
    fig.colorbar(im, ax=ax, fraction=0.025, label="glimpses")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_title(title or f"where the policy looks ({len(policy)} glimpses over {locs.shape[0]} pairs)", fontsize=9)
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px]")
    fig.tight_layout()
    return save_png(fig, out)
