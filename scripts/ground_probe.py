"""How well the road plane reads each pair's step length, per drive and per corner count.

    python scripts/ground_probe.py --data $RAMVO_KITTI --out DIR [--drives 00 02 05 07] [--corners 150 300 600]

For every pair of consecutive frames of each drive: the essential matrix of the epipolar
engine's tracks (ramvo.epipolar.TRACKING), then the road plane (ramvo.ground.GroundScale)
with the given number of road corners, its step length against the ground truth's. No
learned model is involved. Writes DIR/ground-probe.json and DIR/ground-probe.md: pairs with
a plane, the median of predicted / true step, its median and 90th-percentile absolute
error (pairs that move over 5 cm); the JSON also holds each pair's predicted / true step
(``ratio_per_pair``, null: no plane). Its cost: ``ramvo bench --pipeline`` (stage ``ground``).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from ramvo.baselines.classical import ClassicalVO, estimate_motion, gt_step_lengths
from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import to_gray
from ramvo.epipolar import TRACKING
from ramvo.experiment.engines import step_ratios
from ramvo.fileio import write_json
from ramvo.ground import ROAD_TRACKING, GroundScale, GroundSettings


def probe(data: Path, drive: str, corners: list[int]) -> list[dict]:
    seq = read_sequence(data, drive)
    if seq.poses is None:
        raise SystemExit(f"drive {drive} has no ground truth in {data}/poses")
    images = [to_gray(f) for f in seq.frames]
    truth = gt_step_lengths(seq.poses[: len(images)])
    tracker = ClassicalVO(seq.P0, TRACKING)
    motions = [estimate_motion(*tracker.track(a, b), tracker.K, TRACKING) for a, b in zip(images, images[1:])]
    rows = []
    for n in corners:
        ground = GroundScale(tracker, GroundSettings(tracking=replace(ROAD_TRACKING, max_corners=n)))
        steps = [ground.step(ground.estimate(a, b, m)) for a, b, m in zip(images, images[1:], motions)]
        found, ratio = step_ratios(steps, truth)
        err = np.abs(ratio - 1)
        rows.append({"drive": drive, "corners": n, "pairs": len(steps), "found": int(found.sum()),
                     "median_ratio": float(np.median(ratio)), "median_err": float(np.median(err)),
                     "p90_err": float(np.percentile(err, 90)),
                     "ratio_per_pair": [None if s is None else round(s / t, 4) if t > 0 else None
                                        for s, t in zip(steps, truth)]})
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "ratio_per_pair"}), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a KITTI-layout root with poses")
    ap.add_argument("--out", type=Path, required=True, help="folder for ground-probe.json and .md")
    ap.add_argument("--drives", nargs="+", default=["00", "02", "05", "07"])
    ap.add_argument("--corners", nargs="+", type=int, default=[150, 300, 600])
    args = ap.parse_args()
    rows = [r for d in args.drives for r in probe(args.data, d, args.corners)]
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "ground-probe.json", {"data": str(args.data), "rows": rows})
    text = table(rows)
    (args.out / "ground-probe.md").write_text(text)
    print(text)


def table(rows: list[dict]) -> str:
    """The markdown table of the probe's rows."""
    lines = ["| drive | road corners | pairs with a plane | median pred/true step | median error | 90th pct error |",
             "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['drive']} | {r['corners']} | {r['found']} of {r['pairs']} | {r['median_ratio']:.3f} | "
              f"{r['median_err']:.3f} | {r['p90_err']:.3f} |" for r in rows]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
