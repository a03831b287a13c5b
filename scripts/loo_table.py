"""The leave-one-out table of ``scripts/run_loo.sh``: one row per recipe and held-out drive.

    python scripts/loo_table.py runs/loo [--out runs/loo] [--data $RAMVO_KITTI]

Reads OUT/<recipe>/loo-XX/history.jsonl. A fold's figures are the mean of its last three
validated epochs on the held-out drive XX (never its best epoch: choosing the epoch by the
held-out drive would be choosing by the test figure). A recipe's figure is the mean over its
folds (t_rel and r_rel over the drives long enough for them: "(n)" says how many); a recipe
trained with several seeds (folders RECIPE-seedS beside RECIPE, from run_loo.sh with SEED=S)
also gets a row over all its seeds' folds. Writes
loo.md (the table) and loo.png (each recipe's figures, a dot a seed, and the held-out drives'
validation RPE against training CPU time: ramvo.plots.loo) to --out and prints the table.

With --data (the KITTI root the runs read), each held-out drive also gets the row of
constant motion (the mean step of the three training drives, straight ahead), the level a
model must get under, and each fold two columns from its last validation's trajectory
(val/XX.txt): "speed ratio", the mean predicted step length over the true one, and "speed
corr", the correlation of predicted and true step lengths pair by pair: whether the model
sees how fast the car moves, or predicts a typical step.
"""

from __future__ import annotations

import argparse
import re
import statistics
from pathlib import Path

KEYS = (("val_t_rel", "t_rel %", 1), ("val_r_rel", "r_rel deg/100m", 1), ("val_ate", "ATE m", 2),
        ("val_rpe_trans", "RPE m", 3), ("val_rpe_rot", "RPE deg", 3))
LAST = 3  # validated epochs averaged at the end of a fold


def fold_row(history: list[dict]) -> dict[str, float]:
    """A fold's figures: the mean over its last LAST validated epochs (no choice of epoch; the
    mean damps the swing from one epoch to the next), with its last epoch and CPU minutes."""
    validated = [r for r in history if r.get("val_rpe_trans") is not None]
    if not validated:
        return {}
    tail = validated[-LAST:]
    last = tail[-1]
    row = {key: statistics.fmean(float(r[key]) for r in tail) for key, _, _ in KEYS
           if all(r.get(key) is not None for r in tail)}
    row["epoch"] = float(last["epoch"])
    row["cpu_min"] = sum(float(r.get("cpu_seconds") or 0.0) for r in history) / 60.0
    row["train_loss"] = float(last.get("loss", float("nan")))
    return row


def seed_base(name: str) -> str:
    """The recipe of a folder: ``RECIPE-seedS`` (``run_loo.sh`` with ``SEED=S``) is RECIPE's seed S,
    ``RECIPE-seedS-6min`` its shorter runs; the folder without it is seed 0."""
    return re.sub(r"-seed\d+(?=-\d+min$|$)", "", name)


def mean_cells(rows: list[dict[str, float]]) -> str:
    """The mean of each figure over the rows that have it, bold; "(n)" where only n have it."""
    cells = []
    for key, _, digits in KEYS:
        have = [r[key] for r in rows if key in r]
        tag = "" if len(have) == len(rows) else f" ({len(have)})"
        cells.append(f"**{statistics.fmean(have):.{digits}f}**{tag}" if have else "-")
    return " | ".join(cells)


def mean_figures(rows: list[dict[str, float]]) -> dict[str, float]:
    """The mean of each figure over the rows that have it (a seed's folds, or constant motion's)."""
    return {key: statistics.fmean(r[key] for r in rows if key in r) for key, _, _ in KEYS
            if any(key in r for r in rows)}


def constant_rows(data: Path) -> list[dict[str, float]]:
    """Constant motion's figures on each held-out drive, its step from the other three."""
    from ramvo.baselines.constant import constant_motion, mean_step_length
    from ramvo.data.splits import SHARED_SUBSET
    from ramvo.metrics import evaluate
    from ramvo.trajectory import read_kitti

    poses = {f: read_kitti(data / "poses" / f"{f}.txt") for f in SHARED_SUBSET}
    rows = []
    for fold in poses:
        step = mean_step_length([p for f, p in poses.items() if f != fold])
        d = evaluate(poses[fold], constant_motion(len(poses[fold]), step)).to_dict()
        rows.append({"fold": fold, **{f"val_{k}": d[k] for k in ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot")
                                      if d[k] is not None}})
    return rows


def speed_figures(fold: Path, data: Path) -> dict[str, float]:
    """Speed ratio and correlation of the fold's last validated trajectory (empty without one)."""
    import numpy as np

    from ramvo.baselines.classical import gt_step_lengths
    from ramvo.trajectory import read_kitti

    name = fold.name[4:]
    pred_file = fold / "val" / f"{name}.txt"
    if not pred_file.exists():
        return {}
    steps = [gt_step_lengths(read_kitti(f)) for f in (data / "poses" / f"{name}.txt", pred_file)]
    n = min(len(s) for s in steps)
    true, pred = steps[0][:n], steps[1][:n]
    return {"speed_ratio": float(pred.mean() / true.mean()), "speed_corr": float(np.corrcoef(true, pred)[0, 1])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, help="the OUT folder of scripts/run_loo.sh")
    p.add_argument("--out", type=Path, default=None, help="where loo.md and loo.png go (default: runs)")
    p.add_argument("--data", type=Path, default=None, help="KITTI root of the subset (poses/XX.txt): adds constant motion")
    args = p.parse_args()
    out = args.out or args.runs
    out.mkdir(parents=True, exist_ok=True)

    from ramvo.fileio import atomic_open
    from ramvo.plots.loo import plot_loo
    from ramvo.plots.training import read_history

    recipes = sorted(d for d in args.runs.iterdir() if d.is_dir() and any(d.glob("loo-*/history.jsonl")))
    if not recipes:
        raise SystemExit(f"no runs in {args.runs}: expected <recipe>/loo-XX/history.jsonl; run scripts/run_loo.sh first")
    speed = args.data is not None
    extra = " speed ratio | speed corr |" if speed else ""
    lines = ["| recipe | held-out drive | epochs | CPU min | train loss | " + " | ".join(n for _, n, _ in KEYS) + " |"
             + extra, "|---|---|---|---|---|" + "---|" * (len(KEYS) + 2 * speed)]
    curves: dict[str, dict[str, list[list[dict]]]] = {}  # recipe -> held-out drive -> its seeds' histories
    by_seed: dict[str, list[list[dict[str, float]]]] = {}  # recipe -> its seeds' fold rows
    for recipe in recipes:
        rows = []
        for fold in sorted(recipe.glob("loo-*")):
            if not (fold / "history.jsonl").exists():
                continue
            history = read_history(fold)
            row = fold_row(history)
            if not row:
                continue
            curves.setdefault(seed_base(recipe.name), {}).setdefault(fold.name[4:], []).append(history)
            rows.append(row)
            cells = " | ".join(f"{row[k]:.{d}f}" if k in row else "-" for k, _, d in KEYS) + " |"
            if speed:
                s = speed_figures(fold, args.data)
                cells += (f" {s['speed_ratio']:.2f} | {s['speed_corr']:.2f} |" if s else " - | - |")
            lines.append(f"| {recipe.name} | {fold.name[4:]} | {row['epoch']:.0f} | {row['cpu_min']:.1f} | "
                         f"{row['train_loss']:.3f} | " + cells)
        if rows:
            lines.append(f"| **{recipe.name}** | **mean of {len(rows)}** | | | | " + mean_cells(rows) + " |"
                         + (" | |" if speed else ""))
            by_seed.setdefault(seed_base(recipe.name), []).append(rows)
    for base, seeds in by_seed.items():  # a recipe run with several seeds (run_loo.sh SEED=S): all its folds
        if len(seeds) > 1:
            rows = [row for seed in seeds for row in seed]
            lines.append(f"| **{base}, {len(seeds)} seeds** | **mean of {len(rows)}** | | | | " + mean_cells(rows)
                         + " |" + (" | |" if speed else ""))
    constant = None
    if args.data is not None:
        rows = constant_rows(args.data)
        constant = mean_figures(rows)
        for row in rows:
            lines.append(f"| constant motion | {row['fold']} | | | | "
                         + " | ".join(f"{row[k]:.{d}f}" if k in row else "-" for k, _, d in KEYS) + " | | |")
        lines.append(f"| **constant motion** | **mean of {len(rows)}** | | | | " + mean_cells(rows) + " | | |")
    table = "\n".join(lines) + "\n"
    with atomic_open(out / "loo.md") as f:
        f.write(table)
    summary = {base: [mean_figures(rows) for rows in seeds] for base, seeds in by_seed.items()}
    plot_loo(summary, curves, out / "loo.png", constant=constant,
             title="Leave one out: train on three of 00, 02, 05, 07, validate on the fourth")
    print(table, end="")
    print(f"wrote {out / 'loo.md'} and {out / 'loo.png'}")


if __name__ == "__main__":
    main()
