"""The leave-one-out folds of several seeds averaged into one model a fold (a "model soup"), by prediction only.

    python scripts/loo_soup.py SEED_DIR [SEED_DIR ...] --data $RAMVO_KITTI --out FILE.json
        [--init PRETRAINING.pt --alpha 0.25] [--checkpoint last.pt] [--folds 00 02 05 07]

Each SEED_DIR holds the folds loo-XX of one recipe and seed. For each fold the seeds' checkpoints
are averaged uniformly (ramvo.train.blend.soup_checkpoint: same recipe and start, so one basin),
then, with --init, also blended with the pretraining (share --alpha); the held-out drive is
predicted as `ramvo predict` reads it and scored. Writes FILE.json (a row a fold and variant) and
prints the means over the folds (t_rel and r_rel over the drives of 100 m or more).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from ramvo.calibration import predict_drives
from ramvo.fileio import write_json
from ramvo.geometry import rebase
from ramvo.metrics import evaluate
from ramvo.train.blend import blend_checkpoint, soup_checkpoint

KEYS = ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", type=Path, nargs="+", help="folders of the folds loo-XX of one recipe, one per seed")
    ap.add_argument("--data", type=Path, required=True, help="the KITTI-layout root the folds trained on")
    ap.add_argument("--out", type=Path, required=True, help="the JSON file of the rows")
    ap.add_argument("--init", type=Path, help="the checkpoint the folds fine-tuned: also blend the soup with it")
    ap.add_argument("--alpha", type=float, default=0.25, help="with --init: the pretraining's share")
    ap.add_argument("--checkpoint", default="last.pt", help="checkpoint of each fold (default last.pt)")
    ap.add_argument("--folds", nargs="+", default=["00", "02", "05", "07"], help="held-out drives")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fold in args.folds:
            soup = soup_checkpoint([s / f"loo-{fold}" / "checkpoints" / args.checkpoint for s in args.seeds],
                                   Path(tmp) / "soup.pt")
            variants = {"soup": soup}
            if args.init is not None:
                variants[f"soup + blend {args.alpha:g}"] = blend_checkpoint(soup, args.init, args.alpha,
                                                                           Path(tmp) / "blend.pt")
            for name, ck in variants.items():
                truths, preds = predict_drives(ck, args.data, [fold])
                res = evaluate(rebase(truths[fold]), preds[fold], align="se3").to_dict()
                rows.append({"fold": fold, "variant": name, **{k: res.get(k) for k in KEYS}})
    write_json(args.out, {"seeds": [str(s) for s in args.seeds], "init": str(args.init), "alpha": args.alpha,
                          "checkpoint": args.checkpoint, "rows": rows})
    for name in dict.fromkeys(r["variant"] for r in rows):
        mine = [r for r in rows if r["variant"] == name]
        means = {k: statistics.fmean([r[k] for r in mine if r[k] is not None] or [float("nan")]) for k in KEYS}
        print(f"{name}: " + ", ".join(f"{k} {v:.3f}" for k, v in means.items()))


if __name__ == "__main__":
    main()
