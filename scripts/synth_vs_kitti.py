"""Side by side: a synthetic frame and a real KITTI frame, both after ramvo's preprocessing.

    .venv/bin/python scripts/synth_vs_kitti.py [--kitti ROOT (default: $RAMVO_KITTI)] [--out docs/synth_vs_kitti.png]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import load_gray, preprocess
from ramvo.fileio import atomic_path
from ramvo.synth import synthesize


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--kitti", default=os.environ.get("RAMVO_KITTI"), help="KITTI odometry root (default: $RAMVO_KITTI)")
    p.add_argument("--sequence", default="00")
    p.add_argument("--frame", type=int, default=0)
    p.add_argument("--out", default="docs/synth_vs_kitti.png")
    a = p.parse_args()
    if a.kitti is None:
        p.error("no KITTI folder: give --kitti ROOT or set RAMVO_KITTI")
    with tempfile.TemporaryDirectory() as tmp:
        synthesize(tmp, ["00"], 40, seed=0)
        synth = preprocess(load_gray(read_sequence(tmp, "00").frames[30]))
    real = preprocess(load_gray(read_sequence(a.kitti, a.sequence).frames[a.frame]))
    gap = np.full((synth.shape[0], 12), 255, np.uint8)
    both = np.hstack([synth, gap, real])
    both = cv2.cvtColor(cv2.resize(both, None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA), cv2.COLOR_GRAY2BGR)
    for text, x in (("synthetic (ramvo synth)", 10), (f"KITTI {a.sequence} frame {a.frame}", int(0.6 * synth.shape[1]) + 16)):
        cv2.putText(both, text, (x, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.putText(both, text, (x, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    with atomic_path(a.out) as tmp_png:
        cv2.imwrite(str(tmp_png) + ".png", both)
        Path(str(tmp_png) + ".png").replace(tmp_png)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
