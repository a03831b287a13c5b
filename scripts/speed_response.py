"""Does a model read the speed of a drive, or a typical speed? Each drive read at 1 and 2 frames a step.

    python scripts/speed_response.py --data $RAMVO_KITTI --out DIR --drive 00=CKPT --drive 02=CKPT ...

Each drive XX is predicted by its checkpoint as `ramvo predict` does (its own camera from its
calib.txt; all frames, then 1 frame in 2 as `--fps 20` keeps them, where every step is the sum of
two true steps), and its step lengths are set
against the ground truth: the mean true and read step, their correlation pair by pair, and how
much the reading grows when the true step doubles (1 for a reading blind to speed, 2 for an exact
one). Beside it, what a model could see: the median image motion of the classical engine's KLT
tracks (forward-backward checked) in the band of rows 100-330 (where 7 of the 8 glimpses look),
in pixels a metre driven, every third pair. Writes DIR/results.json, DIR/speed.md and the
trajectories DIR/XX-1.txt, DIR/XX-2.txt.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ramvo.baselines.classical import ClassicalVO
from ramvo.baselines.classical import gt_step_lengths as step_lengths
from ramvo.data.kitti import KittiSequence, read_sequence
from ramvo.data.preprocess import load_gray
from ramvo.fileio import write_json
from ramvo.predict import Odometry
from ramvo.sources import sequence_camera
from ramvo.trajectory import write_kitti

BAND = (100, 330)
"""Rows (at 1241x376) of the glimpse band whose image motion is measured."""


def band_flow(seq: KittiSequence, steps: np.ndarray, every: int = 3) -> float:
    """Median KLT motion (px) a metre driven of the tracks that start in the glimpse band."""
    tracker = ClassicalVO(seq.P0)
    per_metre = []
    for t in range(0, len(steps), every):
        if steps[t] < 0.2:
            continue
        a, b = load_gray(seq.frames[t]), load_gray(seq.frames[t + 1])
        mask = np.zeros_like(a)
        mask[BAND[0] : BAND[1]] = 255
        p, q = tracker.track(a, b, mask)
        if len(p) > 5:
            per_metre.append(float(np.median(np.linalg.norm(q - p, axis=1))) / steps[t])
    return float(np.median(per_metre)) if per_metre else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="KITTI-layout root")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and speed.md")
    ap.add_argument("--drive", action="append", required=True, metavar="XX=CKPT",
                    help="a drive and the checkpoint that reads it (repeatable)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for item in args.drive:
        name, ckpt = item.split("=", 1)
        seq = read_sequence(args.data, name)
        if seq.poses is None:
            raise SystemExit(f"speed_response: drive {name} has no ground truth (poses/{name}.txt in {args.data})")
        gt = seq.poses[: len(seq.frames)]
        vo = Odometry.from_checkpoint(ckpt, camera=sequence_camera(seq))
        one, two = vo.predict(seq.frames).poses, vo.predict(seq.frames[::2]).poses
        write_kitti(args.out / f"{name}-1.txt", one)
        write_kitti(args.out / f"{name}-2.txt", two)
        t1, r1 = step_lengths(gt), step_lengths(one)
        t2, r2 = step_lengths(gt[::2]), step_lengths(two)
        rows.append({"drive": name, "checkpoint": ckpt, "true_step": float(t1.mean()), "read_step": float(r1.mean()),
                     "corr": float(np.corrcoef(t1, r1)[0, 1]), "true_step_2": float(t2.mean()),
                     "read_step_2": float(r2.mean()), "corr_2": float(np.corrcoef(t2, r2)[0, 1]),
                     "growth": float(r2.mean() / r1.mean()), "true_growth": float(t2.mean() / t1.mean()),
                     "band_px_per_m": band_flow(seq, t1)})
    lines = ["| drive | true step m | read | corr | 2 frames: true | read | corr | read growth (true) | band px/m |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['drive']} | {r['true_step']:.3f} | {r['read_step']:.3f} | {r['corr']:.2f} | "
                     f"{r['true_step_2']:.3f} | {r['read_step_2']:.3f} | {r['corr_2']:.2f} | "
                     f"{r['growth']:.2f} ({r['true_growth']:.2f}) | {r['band_px_per_m']:.1f} |")
    (args.out / "speed.md").write_text("\n".join(lines) + "\n")
    write_json(args.out / "results.json", {"rows": rows})
    print("\n".join(lines))


if __name__ == "__main__":
    main()
