"""The prediction engines on the drives a leave-one-out harness left out.

    python scripts/loo_engines.py RECIPE_DIR --data $RAMVO_KITTI --out DIR [--checkpoint last.pt]

RECIPE_DIR holds the folds of one recipe and seed (loo-00, loo-02, loo-05, loo-07 from
scripts/run_loo.sh). Each held-out drive XX is predicted with the fold's checkpoint
(default last.pt: no epoch chosen by the held-out drive) by RAM-VO alone, the epipolar
engine (step lengths per pair, and smoothed), classical VO with ground-truth scale and
constant motion (ramvo.experiment.engines). Writes DIR/results.json and DIR/engines.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ramvo.experiment.engines import ENGINE_ROWS, engine_rows, format_engines
from ramvo.fileio import write_json

LOO_DRIVES = ("00", "02", "05", "07")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipe", type=Path, help="folder of the folds loo-XX of one recipe and seed")
    ap.add_argument("--data", type=Path, required=True, help="the KITTI-layout root the folds trained on")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and engines.md")
    ap.add_argument("--checkpoint", default="last.pt", help="checkpoint of each fold (default last.pt)")
    ap.add_argument("--engines", nargs="+", default=list(ENGINE_ROWS), choices=list(ENGINE_ROWS),
                    help="engines to run (default all)")
    ap.add_argument("--folds", nargs="+", default=list(LOO_DRIVES), help="held-out drives (default all four)")
    args = ap.parse_args()
    folds = {d: args.recipe / f"loo-{d}" / "checkpoints" / args.checkpoint for d in args.folds}
    train = {d: [o for o in LOO_DRIVES if o != d] for d in args.folds}
    rows = engine_rows(folds, args.data, train, args.engines)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", {"recipe": str(args.recipe), "checkpoint": args.checkpoint,
                                          "data": str(args.data), "rows": rows})
    table = format_engines(rows)
    (args.out / "engines.md").write_text(table)
    print(table)
    print(json.dumps({"written": [str(args.out / "results.json"), str(args.out / "engines.md")]}))


if __name__ == "__main__":
    main()
