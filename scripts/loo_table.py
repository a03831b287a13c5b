"""The leave-one-out table of ``scripts/run_loo.sh``: one row per recipe and held-out drive
(the CLI of ramvo.experiment.loo.loo_table; ``ramvo experiment --preset loo`` trains and tables in one).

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
from pathlib import Path

from ramvo.experiment.loo import loo_table
from ramvo.fileio import atomic_open
from ramvo.plots.loo import plot_loo


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, help="the OUT folder of scripts/run_loo.sh")
    p.add_argument("--out", type=Path, default=None, help="where loo.md and loo.png go (default: runs)")
    p.add_argument("--data", type=Path, default=None, help="KITTI root of the subset (poses/XX.txt): adds constant motion")
    args = p.parse_args()
    out = args.out or args.runs
    out.mkdir(parents=True, exist_ok=True)
    table = loo_table(args.runs, args.data)
    with atomic_open(out / "loo.md") as f:
        f.write(table.markdown)
    plot_loo(table.summary, table.curves, out / "loo.png", constant=table.constant,
             title="Leave one out: train on three of 00, 02, 05, 07, validate on the fourth")
    print(table.markdown, end="")
    print(f"wrote {out / 'loo.md'} and {out / 'loo.png'}")


if __name__ == "__main__":
    main()
