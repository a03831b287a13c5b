"""Training curves of one run from its ``history.jsonl``: losses, reward, policy std, validation.

Six panels against the epoch: the supervised loss (total, translation,
rotation), the reward ``1 / (1 + L)``, the policy's standard deviation, the
validation loss, the validation drift (t_rel and r_rel where the sequences are
long enough, else the per-frame RPE) and the validation ATE; for a run that
logged them, a third row shows whether the policy can learn: the reward's
spread between pairs and within a pair's rollouts, the spread of the policy
means across pairs and the advantage's size, PPO's clip fraction and the
critic's correlation with the reward. Epochs trained
with the policy update on (after the curriculum's ``rl_start_epoch``) are
shaded; the epoch of the best checkpoint is marked.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any, Sequence

from ..errors import PlotError
from . import save_png

log = logging.getLogger(__name__)

__all__ = ["read_history", "plot_training"]

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd")


def read_history(run: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Per-epoch records of a run folder (or of a ``history.jsonl`` file), sorted by epoch.

    A resumed run may log an epoch twice; the last record of an epoch wins. An
    unreadable line (a write cut short) is skipped with a warning. Raises
    :class:`PlotError` for a missing run or an empty history.
    """
    p = Path(run)
    path = p / "history.jsonl" if p.is_dir() else p
    if not p.exists():
        raise PlotError(f"run {p} does not exist; give a run folder written by `ramvo train` (--out)")
    if not path.is_file():
        raise PlotError(f"run folder {p} has no history.jsonl; is it a `ramvo train` run folder?")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlotError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    by_epoch: dict[int, dict[str, Any]] = {}
    skipped: list[int] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            epoch = int(record["epoch"])
        except (ValueError, KeyError, TypeError):
            skipped.append(lineno)
            continue
        by_epoch[epoch] = record
    if not by_epoch:
        if skipped:
            raise PlotError(f"{path} holds no training-history record (a JSON line with an epoch); "
                            "give a run folder of `ramvo train` or its history.jsonl")
        raise PlotError(f"{path} holds no epoch yet; plot the run once it has finished an epoch")
    if skipped:
        log.warning("%s: %d line(s) are not history records (first: line %d); skipped",
                    path, len(skipped), skipped[0])
    return [by_epoch[e] for e in sorted(by_epoch)]


def _series(history: Sequence[dict[str, Any]], key: str) -> tuple[list[int], list[float]]:
    """(epochs, values) where ``key`` has a number."""
    xs, ys = [], []
    for r in history:
        v = r.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            xs.append(int(r["epoch"]))
            ys.append(float(v))
    return xs, ys


def _panel(ax: Any, history: Sequence[dict[str, Any]], keys: Sequence[tuple[str, str]], title: str,
           ylabel: str, log_scale: bool = False) -> bool:
    """Draw each (key, label) present in the history; a note when none is. Returns whether anything was drawn."""
    drawn = False
    for i, (key, label) in enumerate(keys):
        xs, ys = _series(history, key)
        if not xs:
            continue
        marker = "o" if len(xs) <= 30 else None
        ax.plot(xs, ys, marker=marker, ms=4, lw=1.5, color=COLOURS[i % len(COLOURS)], label=label)
        drawn = True
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if not drawn:
        ax.text(0.5, 0.5, "not recorded in this run", ha="center", va="center", transform=ax.transAxes,
                color="#666666")
        ax.set_yticks([])
        return False
    values = [v for key, _ in keys for v in _series(history, key)[1]]
    if log_scale and min(values) > 0 and max(values) / min(values) > 10:
        ax.set_yscale("log")
    if len(keys) > 1:
        ax.legend(fontsize=8, loc="best")
    return True


def _decorate(ax: Any, history: Sequence[dict[str, Any]], best_epoch: int | None) -> None:
    """Shade the epochs trained with RL on; mark the best checkpoint's epoch."""
    rl = [int(r["epoch"]) for r in history if r.get("rl")]
    if rl and len(rl) < len(history):
        ax.axvspan(min(rl) - 0.5, max(rl) + 0.5, color="#f2c14e", alpha=0.12, lw=0)
    if best_epoch is not None:
        ax.axvline(best_epoch, color="#444444", ls="--", lw=0.9)


def _best_epoch(history: Sequence[dict[str, Any]]) -> tuple[int | None, str]:
    """Epoch of the lowest model-selection metric (as the trainer picks best.pt), and that metric."""
    best: tuple[float, int] | None = None
    metric = ""
    for r in history:
        name = r.get("select_metric")
        if not name:
            continue
        if name == "val_rpe_sum":
            a, b = r.get("val_rpe_trans"), r.get("val_rpe_rot")
            value = a + b if a is not None and b is not None else None
        else:
            value = r.get(name)
        if value is None:
            continue
        if name != metric:  # the trainer restarts the comparison when the metric changes
            best, metric = None, name
        if best is None or value < best[0]:
            best = (float(value), int(r["epoch"]))
    return (best[1] if best else None), metric


def plot_training(history: Sequence[dict[str, Any]], out: str | os.PathLike[str], title: str = "") -> Path:
    """Draw the training curves of ``history`` (records from :func:`read_history`) to the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    if not history:
        raise PlotError("the training history is empty: nothing to plot")
    best_epoch, metric = _best_epoch(history)
    long_enough = bool(_series(history, "val_t_rel")[0])
    drift = ([("val_t_rel", "t_rel [%]"), ("val_r_rel", "r_rel [deg/100 m]")] if long_enough
             else [("val_rpe_trans", "RPE [m]"), ("val_rpe_rot", "RPE [deg]")])
    panels = [
        ([("loss", "total"), ("loss_trans", "translation"), ("loss_rot", "rotation")],
         "training loss (normalised MSE)", "loss", True),
        ([("reward", "reward")], "reward 1 / (1 + L)", "reward", False),
        ([("policy_std", "std")], "policy standard deviation", "std [location units]", False),
        ([("val_loss", "loss")], "validation loss", "loss", True),
        (drift, "validation drift" if long_enough else "validation RPE (per frame)",
         "t_rel, r_rel" if long_enough else "RPE", False),
        ([("val_ate", "ATE")], "validation ATE", "ATE [m]", False),
    ]
    diagnostics = [
        ([("reward_std_between", "between pairs"), ("reward_std_within", "within a pair (rollouts)")],
         "reward spread (std)", "std of 1 / (1 + L)", True),
        ([("policy_mean_spread", "means across pairs"), ("advantage_std", "advantage")],
         "does the policy depend on the state?", "std", True),
        ([("ppo_clip_fraction", "PPO clip fraction"), ("critic_corr", "corr(critic, reward)")],
         "policy update", "fraction, correlation", False),
    ]
    if any(_series(history, key)[0] for keys, *_ in diagnostics for key, _ in keys):
        panels += diagnostics  # a third row: what shows whether the policy learns
    rows = len(panels) // 3
    fig, axes = plt.subplots(rows, 3, figsize=(13, 3.3 * rows), dpi=100)
    epochs = [int(r["epoch"]) for r in history]
    for ax, (keys, name, ylabel, log_scale) in zip(axes.flat, panels):
        if _panel(ax, history, keys, name, ylabel, log_scale):
            _decorate(ax, history, best_epoch)
        ax.set_xlim(min(epochs) - 0.5, max(epochs) + 0.5)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
    notes = [f"{len(history)} epoch{'s' if len(history) != 1 else ''}"]
    if best_epoch is not None:
        notes.append(f"best checkpoint: epoch {best_epoch} (lowest {metric}, dashed line)")
    if any(r.get("rl") for r in history) and not all(r.get("rl") for r in history):
        notes.append("shaded: policy trained (RL on)")
    fig.suptitle((title + "\n" if title else "") + "; ".join(notes), fontsize=10)
    fig.tight_layout()
    return save_png(fig, out)
