"""Leave-one-out folds blended with the pretraining they fine-tuned (ramvo.train.blend), by prediction only.

    python scripts/loo_blend.py RECIPE_DIR [RECIPE_DIR ...] --init PRETRAINING.pt --data $RAMVO_KITTI
        --out DIR [--alphas 0 0.25 0.5] [--checkpoint last.pt] [--folds 00 02 05 07]
    python scripts/loo_blend.py --merge DIR1/results.json DIR2/results.json --out DIR


Each RECIPE_DIR holds the folds loo-XX of one recipe and seed (``ramvo experiment --preset loo``).
For each fold and alpha the fold's checkpoint (default last.pt: no epoch chosen by the held-out
drive) is blended with PRETRAINING.pt, ``(1 - alpha) fine + alpha init``, and the held-out drive
predicted and scored as validation scores it (alpha 0 gives the checkpoint's own figures).
Writes DIR/results.json (every fold, seed and alpha) and DIR/blend.md: per alpha, the mean over
the folds of each seed (t_rel and r_rel over the drives of 100 m or more), then the mean over the
seeds +- their spread, and the paired difference to alpha 0. With --merge, the table of several
such runs' results.json together (the same alphas; no prediction).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from ramvo.calibration import predict_drives
from ramvo.fileio import write_json
from ramvo.geometry import rebase
from ramvo.metrics import evaluate
from ramvo.progress import progress_bar
from ramvo.train.blend import blend_checkpoint

LOO_DRIVES = ("00", "02", "05", "07")
KEYS = (("t_rel", "t_rel %", 1), ("r_rel", "r_rel deg/100m", 2), ("ate", "ATE m", 2),
        ("rpe_trans", "RPE m", 3), ("rpe_rot", "RPE deg", 3))


def _mean(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return statistics.fmean(kept) if kept else None


def _cell(values: list[float], digits: int) -> str:
    if not values:
        return "-"
    m = statistics.fmean(values)
    return f"{m:.{digits}f}" + (f" ± {statistics.stdev(values):.{digits}f}" if len(values) > 1 else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipes", type=Path, nargs="*", help="folders of the folds loo-XX of one recipe, one per seed")
    ap.add_argument("--init", type=Path, help="the checkpoint the folds fine-tuned (--init-from)")
    ap.add_argument("--data", type=Path, help="the KITTI-layout root the folds trained on")
    ap.add_argument("--merge", type=Path, nargs="+", help="results.json of earlier runs to tabulate together")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and blend.md")
    ap.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.25, 0.5], help="shares of the initial weights")
    ap.add_argument("--checkpoint", default="last.pt", help="checkpoint of each fold (default last.pt)")
    ap.add_argument("--folds", nargs="+", default=list(LOO_DRIVES), help="held-out drives (default all four)")
    args = ap.parse_args()
    if args.merge:
        runs = [json.loads(p.read_text()) for p in args.merge]
        rows = [r for run in runs for r in run["rows"]]
        alphas = list(dict.fromkeys(r["alpha"] for r in rows))
        seeds = list(dict.fromkeys(r["recipe"] for r in rows))
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "results.json", {"merged": [str(p) for p in args.merge], "init": runs[0]["init"],
                                              "checkpoint": runs[0]["checkpoint"], "rows": rows})
        _write_table(args.out, rows, seeds, alphas, runs[0]["init"], runs[0]["checkpoint"])
        return
    if not args.recipes or args.init is None or args.data is None:
        ap.error("give the recipe folders, --init and --data (or --merge)")
    rows = []
    jobs = [(r, d, a) for r in args.recipes for d in args.folds for a in args.alphas]
    with tempfile.TemporaryDirectory() as tmp, progress_bar(total=len(jobs), desc="blend", unit="fold") as bar:
        for recipe, drive, alpha in jobs:
            src = recipe / f"loo-{drive}" / "checkpoints" / args.checkpoint
            ck = blend_checkpoint(src, args.init, alpha, Path(tmp) / "blend.pt")
            truths, preds = predict_drives(ck, args.data, [drive])
            res = evaluate(rebase(truths[drive]), preds[drive], align="se3").to_dict()
            rows.append({"recipe": recipe.name, "fold": drive, "alpha": alpha,
                         **{k: res.get(k) for k, _, _ in KEYS}})
            bar.update(1)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "results.json", {"init": str(args.init), "checkpoint": args.checkpoint,
                                          "data": str(args.data), "rows": rows})
    _write_table(args.out, rows, [r.name for r in args.recipes], args.alphas, args.init, args.checkpoint)


def _write_table(out: Path, rows: list[dict], seeds: list[str], alphas: list[float], init: object,
                 checkpoint: str) -> None:
    per_seed = {(s, a): {k: _mean([r[k] for r in rows if r["recipe"] == s and r["alpha"] == a]) for k, _, _ in KEYS}
                for s in seeds for a in alphas}
    lines = ["| alpha | " + " | ".join(seeds) + " |", "|---|" + "---|" * len(seeds)]
    for a in alphas:
        lines.append(f"| {a:g} | " + " | ".join(
            f"{per_seed[s, a]['t_rel']:.1f} / {per_seed[s, a]['r_rel']:.2f}" for s in seeds) + " |")
    lines += ["", "t_rel % / r_rel deg/100m of each seed (mean over its folds).", "",
              "| alpha | seeds | " + " | ".join(c for _, c, _ in KEYS) + " | t_rel - alpha 0 | 02 t_rel |",
              "|---|---|" + "---|" * (len(KEYS) + 2)]
    base = alphas[0]
    for a in alphas:
        cells = [_cell([per_seed[s, a][k] for s in seeds if per_seed[s, a][k] is not None], d) for k, _, d in KEYS]
        diff = _cell([per_seed[s, a]["t_rel"] - per_seed[s, base]["t_rel"] for s in seeds], 1)
        o2 = [r["t_rel"] for r in rows if r["fold"] == "02" and r["alpha"] == a and r["t_rel"] is not None]
        o2s = f"{min(o2):.1f}-{max(o2):.1f}" if o2 else "-"
        lines.append(f"| {a:g} | {len(seeds)} | " + " | ".join(cells) + f" | {diff} | {o2s} |")
    lines += ["", f"Each fold's {checkpoint} blended with {init}; the difference is paired by seed, "
              f"against alpha {base:g}."]
    (out / "blend.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
