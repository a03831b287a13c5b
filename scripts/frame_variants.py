"""Copies of drives with their frames changed, to ask what in a drive's look a model reads.

    python scripts/frame_variants.py --data ROOT --drive 02 --drive 00 --out DIR [--frames N] [--kinds blur contrast ...]

For each kind, DIR/KIND is a KITTI-layout root holding each drive's first N frames (all: no
--frames) as PNG, changed by KIND, with its calib.txt, times.txt and ground truth cut to the same
frames; a model's readings of DIR/KIND and of the drive as it is then differ only by the change.
Kinds (intensities 0-255): `same` (unchanged: a cut of the drive), `blur` (Gaussian, sigma 1.5 px),
`contrast` (halved about mid-grey), `clip` (highlights cut at 170), `gamma` (1.6: darker mid-tones),
`half` (half the resolution, then back up: no fine texture), `noise` (Gaussian, sigma 6, the same
draws for a frame on every run).
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import load_gray
from ramvo.trajectory import write_kitti

Change = Callable[[np.ndarray, int], np.ndarray]


def _half(x: np.ndarray, _: int) -> np.ndarray:
    small = cv2.resize(x, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (x.shape[1], x.shape[0]), interpolation=cv2.INTER_LINEAR)


KINDS: dict[str, Change] = {
    "same": lambda x, i: x,
    "blur": lambda x, i: cv2.GaussianBlur(x, (0, 0), 1.5),
    "contrast": lambda x, i: 128 + 0.5 * (x - 128),
    "clip": lambda x, i: np.minimum(x, 170),
    "gamma": lambda x, i: 255 * (x / 255) ** 1.6,
    "half": _half,
    "noise": lambda x, i: x + np.random.default_rng(i).normal(0, 6, x.shape),
}


def write_variant(data: Path, drive: str, out: Path, kind: str, frames: int | None = None) -> Path:
    """Write drive ``drive`` of ``data`` changed by ``kind`` into the KITTI-layout root ``out``."""
    seq = read_sequence(data, drive)
    n = len(seq.frames) if frames is None else min(frames, len(seq.frames))
    src = Path(seq.frames[0]).parent.parent
    dst = out / "sequences" / drive
    (dst / "image_0").mkdir(parents=True, exist_ok=True)
    (out / "poses").mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "calib.txt", dst / "calib.txt")
    if (src / "times.txt").exists():
        times = (src / "times.txt").read_text().splitlines()[:n]
        (dst / "times.txt").write_text("\n".join(times) + "\n")
    if seq.poses is not None:
        write_kitti(out / "poses" / f"{drive}.txt", seq.poses[:n])
    change = KINDS[kind]
    for i, frame in enumerate(seq.frames[:n]):
        x = load_gray(frame).astype(np.float32)
        y = np.clip(np.rint(change(x, i)), 0, 255).astype(np.uint8)
        cv2.imwrite(str(dst / "image_0" / f"{i:06d}.png"), y)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="KITTI-layout root")
    ap.add_argument("--drive", action="append", required=True, help="a drive to copy (repeatable)")
    ap.add_argument("--out", type=Path, required=True, help="folder for one root per kind")
    ap.add_argument("--frames", type=int, default=None, help="the first N frames of each drive (default: all)")
    ap.add_argument("--kinds", nargs="+", default=[k for k in KINDS if k != "same"], choices=list(KINDS))
    args = ap.parse_args()
    for kind in args.kinds:
        for drive in args.drive:
            write_variant(args.data, drive, args.out / kind, kind, args.frames)
        print(f"{args.out / kind}: {', '.join(args.drive)} ({kind})")


if __name__ == "__main__":
    main()
