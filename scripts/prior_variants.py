"""Which components a planar motion prior should zero, on the drives a leave-one-out harness left out.

    python scripts/prior_variants.py RECIPE_DIR --data $RAMVO_KITTI --out FILE.json

Each held-out drive XX (RECIPE_DIR/loo-XX, finished folds only) is predicted once by its fold's
last.pt; the predicted relative poses ``(roll, pitch, yaw, x, y, z)`` are then integrated with
some components set to zero (none; roll and pitch, the prior ``ramvo.prior`` ships; pitch;
roll; roll, pitch and the vertical step y) and evaluated against the ground truth. Prints and
writes one row a (drive, variant), then the means over the drives.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ramvo.data.kitti import read_sequence
from ramvo.experiment.engines import _figures
from ramvo.fileio import write_json
from ramvo.geometry import integrate, vector_to_pose
from ramvo.predict import Odometry
from ramvo.prior import PLANAR_ZEROED
from ramvo.sources import sequence_camera

VARIANTS = {"none": [], "roll+pitch": list(PLANAR_ZEROED), "pitch": [1], "roll": [0], "roll+pitch+y": [0, 1, 4]}
KEYS = ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipe", type=Path, help="folder of the folds loo-XX of one recipe and seed")
    ap.add_argument("--data", type=Path, required=True, help="the KITTI-layout root the folds trained on")
    ap.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    args = ap.parse_args()
    rows = []
    for fold in sorted(args.recipe.glob("loo-*")):
        if not (fold / "done").exists():
            continue
        drive = fold.name.removeprefix("loo-")
        seq = read_sequence(args.data, drive)
        gt = seq.poses[: len(seq.frames)]
        rel = Odometry.from_checkpoint(fold / "checkpoints" / "last.pt", camera=sequence_camera(seq)).predict(
            seq.frames).relative
        for name, zeroed in VARIANTS.items():
            r = rel.copy()
            r[:, zeroed] = 0.0
            figures = _figures(gt, integrate(vector_to_pose(r)))
            rows.append({"drive": drive, "variant": name, **{k: figures[k] for k in KEYS}})
            print(rows[-1], flush=True)
    means = {}
    for name in VARIANTS:
        mine = [r for r in rows if r["variant"] == name]
        means[name] = {k: statistics.fmean([r[k] for r in mine if r[k] is not None]) for k in KEYS}
        print(name, {k: round(v, 3) for k, v in means[name].items()})
    write_json(args.out, {"recipe": str(args.recipe), "rows": rows, "means": means})


if __name__ == "__main__":
    main()
