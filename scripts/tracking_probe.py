"""The epipolar engine's Lucas-Kanade window: rotation and road-plane scale against CPU time.

    python scripts/tracking_probe.py --data $RAMVO_KITTI --out DIR [--drives 00 02 05 07] [--windows 15 11 9]

For each drive and each window side (pixels; both the main tracks and the road's, as the
engine tracks them): classical VO on the engine's tracks (ramvo.epipolar.TRACKING with that
window) with the ground truth's step lengths, so that only the rotation and direction are
judged (t_rel, r_rel, RPE deg), and the road plane's step against the true step (pairs with
a plane, median and 90th-percentile |pred / true - 1| over pairs that move over 5 cm), the
road plane on the main tracks of the same window. No learned model is involved. CPU ms a
frame: the process's CPU time of each tracking, OpenCV on one thread (a ratio between
windows; the engine's frames/s come from ``ramvo bench --pipeline``). Writes
DIR/tracking-probe.json and DIR/tracking-probe.md.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from ramvo.baselines.classical import ClassicalVO, estimate_motion, gt_step_lengths
from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import to_gray
from ramvo.epipolar import TRACKING
from ramvo.experiment.engines import step_ratios
from ramvo.fileio import write_json
from ramvo.ground import GroundScale
from ramvo.metrics import evaluate


def probe(data: Path, drive: str, windows: list[int]) -> list[dict]:
    seq = read_sequence(data, drive)
    if seq.poses is None:
        raise SystemExit(f"drive {drive} has no ground truth in {data}/poses")
    images = [to_gray(f) for f in seq.frames]
    gt = seq.poses[: len(images)]
    truth = gt_step_lengths(gt)
    rows = []
    for w in windows:
        settings = replace(TRACKING, lk_window=w)
        tracker = ClassicalVO(seq.P0, settings)
        start = time.process_time()
        tracks = [tracker.track(a, b) for a, b in zip(images, images[1:])]
        motions = [estimate_motion(p0, p1, tracker.K, settings) for p0, p1 in tracks]
        track_ms = (time.process_time() - start) * 1000 / len(motions)
        result = ClassicalVO(seq.P0, settings).run(images, truth)
        ev = evaluate(gt, result.poses, align="se3", truncate=True)
        ground = GroundScale(tracker)
        start = time.process_time()
        steps = [ground.step(ground.estimate(a, b, m)) for a, b, m in zip(images, images[1:], motions)]
        road_ms = (time.process_time() - start) * 1000 / len(motions)
        found, ratio = step_ratios(steps, truth)
        err = np.abs(ratio - 1)
        rows.append({"drive": drive, "window": w, "pairs": len(steps), "t_rel": ev.kitti.t_rel,
                     "r_rel": ev.kitti.r_rel, "rpe_rot": ev.rpe.rot_rmse, "failures": result.failures,
                     "found": int(found.sum()), "median_err": float(np.median(err)),
                     "p90_err": float(np.percentile(err, 90)), "track_ms": track_ms, "road_ms": road_ms})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def _cell(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def table(rows: list[dict]) -> str:
    """The markdown table of the probe's rows."""
    lines = ["| drive | LK window | t_rel % (true steps) | r_rel deg/100m | RPE deg | pairs with a plane | "
             "plane median error | 90th pct error | CPU ms: track, road |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    lines += [f"| {r['drive']} | {r['window']} | {_cell(r['t_rel'], 2)} | {_cell(r['r_rel'], 2)} | "
              f"{r['rpe_rot']:.4f} | {r['found']} of {r['pairs']} | {r['median_err']:.3f} | {r['p90_err']:.3f} | "
              f"{r['track_ms']:.1f}, {r['road_ms']:.1f} |" for r in rows]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a KITTI-layout root with poses")
    ap.add_argument("--out", type=Path, required=True, help="folder for tracking-probe.json and .md")
    ap.add_argument("--drives", nargs="+", default=["00", "02", "05", "07"])
    ap.add_argument("--windows", nargs="+", type=int, default=[15, 11, 9])
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rows = [r for d in args.drives for r in probe(args.data, d, args.windows)]
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "tracking-probe.json", {"data": str(args.data), "rows": rows})
    text = table(rows)
    (args.out / "tracking-probe.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
