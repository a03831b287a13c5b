"""docs/experiment_07.png: KITTI 07 (frames 0-159) predicted by seed 0 of each model of a
`baselines` experiment (`ramvo experiment --preset baselines --recipe cpu-epochs`), with the
epipolar engine's road-plane row of RAM-VO, classical VO (ground-truth scale) and constant motion.

    python scripts/plot_experiment_07.py [EXPERIMENT_DIR] [--data $RAMVO_KITTI] [--out docs/experiment_07.png]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ramvo.plots.trajectories import plot_trajectories
from ramvo.trajectory import read_kitti


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("experiment", type=Path, nargs="?", default=Path("runs/experiments/kitti-subset/baselines"))
    p.add_argument("--data", type=Path, default=Path(os.environ.get("RAMVO_KITTI", "../shared/data/kitti")))
    p.add_argument("--out", type=Path, default=Path("docs/experiment_07.png"))
    args = p.parse_args()
    results = args.experiment / "results.json"
    if not results.is_file():
        sys.exit(f"plot_experiment_07.py: no {results}; run `ramvo experiment --preset baselines --recipe "
                 f"cpu-epochs --out {args.experiment}` first")
    runs = {r["config"]: Path(r["run"]) for r in json.loads(results.read_text())["runs"] if r["seed"] == 0}
    learned = {"RAM-VO PPO 256 (seed 0)": ("ppo-256", "pred"),
               "the same + epipolar + ground-plane scale": ("ppo-256", "epipolar-ground/pred"),
               "DeepVO-small (seed 0)": ("deepvo-small", "pred")}
    preds = {name: runs[config] / sub / "07.txt" for name, (config, sub) in learned.items()
             if config in runs}  # a table run with --configs has only some
    preds["classical VO (GT scale)"] = args.experiment / "baselines" / "classical" / "pred" / "07.txt"
    preds["constant motion"] = args.experiment / "baselines" / "constant" / "pred" / "07.txt"
    plot_trajectories(read_kitti(args.data / "poses" / "07.txt"), {k: read_kitti(v) for k, v in preds.items()},
                      args.out, title="KITTI 07, frames 0-159 (validation): 5 epochs on 00, 02, 05 (frames 0-299)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
