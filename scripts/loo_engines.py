"""The prediction engines on the drives a leave-one-out harness left out.

    python scripts/loo_engines.py RECIPE_DIR --data $RAMVO_KITTI --out DIR [--checkpoint last.pt] [--calibrate]
        [--deepvo DEEPVO_DIR]

RECIPE_DIR holds the folds of one recipe and seed (loo-00, loo-02, loo-05, loo-07 from
`ramvo experiment --preset loo`). Each held-out drive XX is predicted with the fold's
checkpoint (default last.pt: no epoch chosen by the held-out drive) by RAM-VO alone (also with
the planar motion prior, ramvo.prior), the epipolar engine (RAM-VO's step lengths per pair,
smoothed, and the road plane's), classical VO with ground-truth scale and constant motion
(ramvo.experiment.engines); with --calibrate also RAM-VO alone calibrated on the other folds (ramvo.experiment.loo.calibrate_folds: each
fold's output calibration fitted on the other three folds' held-out drives; written as
loo-XX/checkpoints/calibrated.pt); with --deepvo also DeepVO-small, each drive by the fold
of DEEPVO_DIR that did not train on it. Writes DIR/results.json and DIR/engines.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ramvo.experiment.engines import DEFAULT_ENGINES, ENGINE_ROWS, engine_rows, format_engines
from ramvo.experiment.loo import CALIBRATED, calibrate_folds
from ramvo.fileio import write_json

LOO_DRIVES = ("00", "02", "05", "07")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipe", type=Path, help="folder of the folds loo-XX of one recipe and seed")
    ap.add_argument("--data", type=Path, required=True, help="the KITTI-layout root the folds trained on")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and engines.md")
    ap.add_argument("--checkpoint", default="last.pt", help="checkpoint of each fold (default last.pt)")
    ap.add_argument("--engines", nargs="+", default=list(DEFAULT_ENGINES),
                    choices=list(ENGINE_ROWS), help="engines to run (default all; calibrated with --calibrate)")
    ap.add_argument("--calibrate", action="store_true",
                    help="calibrate each fold on the other folds' held-out drives and add its row")
    ap.add_argument("--axes", default="rotation", choices=["rotation", "yaw", "all"],
                    help="with --calibrate: the components that get a gain (default rotation)")
    ap.add_argument("--folds", nargs="+", default=list(LOO_DRIVES), help="held-out drives (default all four)")
    ap.add_argument("--deepvo", type=Path, default=None, metavar="DIR",
                    help="the folds loo-XX of the deepvo-small recipe (ramvo experiment --preset loo --recipe "
                         "deepvo-small): adds its row, each drive predicted by the DeepVO-small that did not train on it")
    args = ap.parse_args()
    folds = {d: args.recipe / f"loo-{d}" / "checkpoints" / args.checkpoint for d in args.folds}
    train = {d: [o for o in LOO_DRIVES if o != d] for d in args.folds}
    calibrated, cals = None, {}
    if args.calibrate:
        cals = calibrate_folds(args.recipe, args.data, args.axes, checkpoint=args.checkpoint, folds=args.folds)
        calibrated = {d: folds[d].with_name(CALIBRATED) for d in args.folds}
        engines = list(dict.fromkeys([args.engines[0], "calibrated", *args.engines[1:]]))
    else:
        engines = args.engines
    baselines = {}
    if args.deepvo is not None:
        baselines["deepvo-small"] = {d: args.deepvo / f"loo-{d}" / "checkpoints" / args.checkpoint for d in args.folds}
        engines = list(dict.fromkeys([*engines[:1], "deepvo-small", *engines[1:]]))
    rows = engine_rows(folds, args.data, train, engines, calibrated=calibrated, baselines=baselines)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", {"recipe": str(args.recipe), "checkpoint": args.checkpoint,
                                          "data": str(args.data), "rows": rows,
                                          "calibrations": {d: c.to_dict() for d, c in cals.items()}})
    table = format_engines(rows)
    (args.out / "engines.md").write_text(table)
    print(table)
    print(json.dumps({"written": [str(args.out / "results.json"), str(args.out / "engines.md")]}))


if __name__ == "__main__":
    main()
