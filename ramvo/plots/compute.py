"""Accuracy against training compute: validation error of several runs against the CPU time
their training epochs took (the ``cpu_seconds`` of each ``history.jsonl`` record).

One line per run (a seed), one colour per model; the panels are the validation RPE in
translation and in rotation and the validation ATE, each at the epochs that were validated.
This is the figure of ``ramvo experiment budget``: models given the same CPU budget.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..errors import PlotError
from . import save_png
from .training import COLOURS, read_history

__all__ = ["compute_curve", "plot_compute"]

PANELS = (("val_rpe_trans", "validation RPE (m)"), ("val_rpe_rot", "validation RPE (deg)"),
          ("val_ate", "validation ATE (m)"))


def compute_curve(history: Sequence[Mapping[str, Any]], key: str,
                  start_minutes: float = 0.0) -> tuple[list[float], list[float]]:
    """(cumulative training CPU minutes, ``key``) at each epoch of ``history`` that has ``key``;
    the minutes count from ``start_minutes`` (e.g. those of the pretraining a run started from)."""
    xs, ys, spent = [], [], start_minutes * 60.0
    for record in history:
        spent += float(record.get("cpu_seconds") or 0.0)
        value = record.get(key)
        if value is not None:
            xs.append(spent / 60.0)
            ys.append(float(value))
    return xs, ys


def plot_compute(runs: Mapping[str, Sequence[str | os.PathLike[str]]], out: str | os.PathLike[str],
                 title: str | None = None,
                 references: Mapping[str, Mapping[str, float | None]] | None = None,
                 start_minutes: Mapping[str, float] | None = None) -> Path:
    """Draw the runs of each model (label -> run folders) against training CPU minutes.

    ``start_minutes`` (label -> minutes) shifts a model's curves by the CPU time its runs had
    before (the pretraining they were fine-tuned from), marked by a bar along the x axis.

    ``references`` (label -> panel key -> value) draws a dashed horizontal line per label, e.g.
    what constant motion scores on the validation sequence: the level a model must get under.
    """
    import matplotlib.pyplot as plt

    histories = {label: [read_history(r) for r in folders] for label, folders in runs.items() if folders}
    if not histories:
        raise PlotError("no runs to plot; give at least one run folder per model")
    if not any(r.get("cpu_seconds") for hs in histories.values() for h in hs for r in h):
        raise PlotError("the runs' histories have no cpu_seconds; they were trained before "
                        "ramvo recorded training CPU time, so retrain them")
    starts = {label: (start_minutes or {}).get(label, 0.0) for label in histories}
    bars = [(colour, starts[label]) for colour, label in zip(COLOURS * 4, histories) if starts[label] > 0]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(5 * len(PANELS), 4), constrained_layout=True)
    for ax, (key, name) in zip(axes, PANELS):
        for colour, (label, hs) in zip(COLOURS * 4, histories.items()):
            for i, history in enumerate(hs):
                xs, ys = compute_curve(history, key, starts[label])
                if xs:
                    ax.plot(xs, ys, "-o", color=colour, ms=3, lw=1.2, alpha=0.8,
                            label=label if i == 0 else None)
        for i, (colour, start) in enumerate(bars):  # one bar a fine-tuned model, stacked
            ax.axvspan(0, start, ymin=0.025 * i, ymax=0.025 * (i + 1), color=colour, alpha=0.7, lw=0)
        for style, (label, values) in zip(("--", ":", "-."), (references or {}).items()):
            if values.get(key) is not None:
                ax.axhline(float(values[key]), color="0.35", ls=style, lw=1, label=label)
        ax.set_xlabel("training CPU time (min, all threads" + (", pretraining included: bars)" if bars else ")"))
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return save_png(fig, out)
