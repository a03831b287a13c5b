"""Does a model read the speed of a drive, or a typical speed? Each drive read at 1 and 2 frames a step.

    python scripts/speed_response.py --data $RAMVO_KITTI --out DIR --drive 00=CKPT --drive 02=CKPT ...

Each drive XX is predicted by its checkpoint as `ramvo predict` does (all frames, then 1 frame in
2 with `--fps 20`, where every step is the sum of two true steps), and its step lengths are set
against the ground truth: the mean true and read step, their correlation pair by pair, and how
much the reading grows when the true step doubles (1 for a reading blind to speed, 2 for an exact
one). Beside it, what a model could see: the median image motion of KLT corners in the band of
rows 100-330 (where 7 of the 8 glimpses look), in pixels a metre driven, every third pair.
Writes DIR/results.json and DIR/speed.md.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from ramvo.data.kitti import read_sequence
from ramvo.fileio import write_json
from ramvo.trajectory import read_kitti

BAND = (100, 330)
"""Rows (at 1241x376) of the glimpse band whose image motion is measured."""


def _steps(poses: np.ndarray) -> np.ndarray:
    rel = np.linalg.inv(poses[:-1]) @ poses[1:]
    return np.linalg.norm(rel[:, :3, 3], axis=1)


def _predict(ckpt: str, images: Path, out: Path, stride: int) -> np.ndarray:
    cmd = [sys.executable, "-m", "ramvo", "predict", "--checkpoint", ckpt, "--images", str(images),
           "--out", str(out), "--no-progress", *(["--fps", str(10 * stride)] if stride > 1 else [])]
    subprocess.run(cmd, check=True, capture_output=True)
    return read_kitti(out)


def band_flow(frames: list[Path], steps: np.ndarray, every: int = 3) -> float:
    """Median KLT motion (px) a metre driven of the corners in the glimpse band."""
    per_metre = []
    for t in range(0, len(steps), every):
        a, b = (cv2.imread(str(frames[k]), cv2.IMREAD_GRAYSCALE) for k in (t, t + 1))
        p = cv2.goodFeaturesToTrack(a, 800, 0.01, 8)
        if p is None or steps[t] < 0.2:
            continue
        q, ok, _ = cv2.calcOpticalFlowPyrLK(a, b, p, None, winSize=(21, 21), maxLevel=3)
        p, q = p[ok[:, 0] == 1, 0], q[ok[:, 0] == 1, 0]
        inside = (p[:, 1] > BAND[0]) & (p[:, 1] < BAND[1])
        if inside.sum() > 5:
            per_metre.append(float(np.median(np.linalg.norm(q - p, axis=1)[inside])) / steps[t])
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
        gt = seq.poses
        assert gt is not None, f"drive {name} has no poses"
        one = _predict(ckpt, seq.frames[0].parent, args.out / f"{name}-1.txt", 1)
        two = _predict(ckpt, seq.frames[0].parent, args.out / f"{name}-2.txt", 2)
        t1, r1 = _steps(gt[: len(one)]), _steps(one)
        t2, r2 = _steps(gt[: 2 * len(two) - 1 : 2]), _steps(two)
        rows.append({"drive": name, "checkpoint": ckpt, "true_step": float(t1.mean()), "read_step": float(r1.mean()),
                     "corr": float(np.corrcoef(t1, r1)[0, 1]), "true_step_2": float(t2.mean()),
                     "read_step_2": float(r2.mean()), "corr_2": float(np.corrcoef(t2, r2)[0, 1]),
                     "growth": float(r2.mean() / r1.mean()), "true_growth": float(t2.mean() / t1.mean()),
                     "band_px_per_m": band_flow(list(seq.frames), t1)})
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
