"""Leave-one-out recipe comparison (``ramvo experiment --preset loo``): which recipe generalises.

The top row is one panel per figure (t_rel, r_rel, RPE in translation and rotation): a
recipe per line (its number of seeds, and of drives where not all, in brackets), a small
dot per seed (the mean over that seed's held-out drives), a diamond for the mean over its
seeds (hollow where the recipe was not run on every drive, so that its mean is over other
drives), and constant motion's level as a dashed line. The bottom row is one panel per
held-out drive: its validation RPE against the training CPU time, a line per seed in its
recipe's colour.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..errors import PlotError
from . import save_png
from .compute import compute_curve

__all__ = ["FIGURES", "plot_loo"]

FIGURES = (("val_t_rel", "t_rel (%)"), ("val_r_rel", "r_rel (deg/100 m)"),
           ("val_rpe_trans", "RPE (m)"), ("val_rpe_rot", "RPE (deg)"))
"""The top row's panels: history key and axis label."""


def plot_loo(summary: Mapping[str, Sequence[Mapping[str, float]]],
             curves: Mapping[str, Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]],
             out: str | os.PathLike[str], constant: Mapping[str, float] | None = None,
             title: str | None = None) -> Path:
    """Draw the leave-one-out comparison of several recipes.

    ``summary``: recipe -> one mapping per seed (figure key -> mean over the seed's folds).
    ``curves``: recipe -> held-out drive -> the histories of its seeds on that drive.
    ``constant``: figure key -> constant motion's mean over the drives (dashed line).
    """
    import matplotlib.pyplot as plt

    recipes = [r for r in summary if summary[r]]
    if not recipes:
        raise PlotError("no recipes to plot; give at least one recipe with a validated fold")
    drives = sorted({d for r in recipes for d in curves.get(r, {})})
    cmap = plt.get_cmap("tab20" if len(recipes) > 10 else "tab10")
    order = list(range(0, cmap.N, 2)) + list(range(1, cmap.N, 2)) if cmap.N == 20 else list(range(cmap.N))
    colour = {r: cmap(order[i % cmap.N]) for i, r in enumerate(recipes)}  # tab20: its dark shades first
    cols = max(len(FIGURES), len(drives), 1)
    height = max(3.0, 0.28 * len(recipes) + 1.2)
    fig, axes = plt.subplots(2, cols, figsize=(4.2 * cols, height + 3.6), squeeze=False,
                             gridspec_kw={"height_ratios": [height, 3.6]}, constrained_layout=True)
    rows = range(len(recipes))[::-1]  # the first recipe at the top
    for ax, (key, name) in zip(axes[0], FIGURES):
        for y, recipe in zip(rows, recipes):
            values = [s[key] for s in summary[recipe] if s.get(key) is not None]
            if values:
                ax.plot(values, [y] * len(values), "o", color=colour[recipe], ms=4, alpha=0.6)
                partial = len(curves.get(recipe, {})) < len(drives)  # a mean over other drives: hollow
                ax.plot([sum(values) / len(values)], [y], "D", color=colour[recipe], ms=8, mec="k", mew=0.6,
                        mfc="none" if partial else colour[recipe])
        if constant and constant.get(key) is not None:
            ax.axvline(float(constant[key]), color="0.35", ls="--", lw=1, label="constant motion")
            ax.legend(fontsize=8, loc="lower right")
        ax.set_yticks(list(rows))
        ax.set_yticklabels([_label(r, summary, curves, len(drives)) for r in recipes] if ax is axes[0][0]
                           else [""] * len(recipes), fontsize=8)
        ax.set_ylim(-0.7, len(recipes) - 0.3)
        ax.set_xlabel(name + ", mean of the held-out drives")
        ax.grid(alpha=0.3)
    for ax, drive in zip(axes[1], drives):
        for recipe in recipes:
            for history in curves.get(recipe, {}).get(drive, []):
                xs, ys = compute_curve(history, "val_rpe_trans")
                if xs:
                    ax.plot(xs, ys, "-o", color=colour[recipe], ms=2.5, lw=1, alpha=0.8)
        ax.set_title(f"held out: {drive}", fontsize=10)
        ax.set_xlabel("training CPU time (min, all threads)")
        ax.set_ylabel("validation RPE (m)")
        ax.grid(alpha=0.3)
    for ax in list(axes[0][len(FIGURES):]) + list(axes[1][len(drives):]):
        ax.axis("off")
    if title:
        fig.suptitle(title)
    return save_png(fig, out)


def _label(recipe: str, summary: Mapping[str, Sequence[Any]], curves: Mapping[str, Mapping[str, Any]],
           drives: int) -> str:
    """A recipe's tick label: its name, how many seeds, and how many drives where not all."""
    notes = []
    if len(summary[recipe]) > 1:
        notes.append(f"{len(summary[recipe])} seeds")
    if len(curves.get(recipe, {})) < drives:
        notes.append(f"{len(curves.get(recipe, {}))} of {drives} drives")
    return recipe + (f" ({', '.join(notes)})" if notes else "")
