"""Write the constant-motion (or zero-motion) trajectory for a sequence.

Constant motion is the mean training step length straight ahead, every frame:

    .venv/bin/python scripts/baseline_trajectory.py --train-poses ../shared/data/kitti/poses/{00,02,05}.txt \
        --frames 160 --out const07.txt
"""

from __future__ import annotations

import argparse

from ramvo.baselines.constant import constant_motion, mean_step_length, zero_motion
from ramvo.trajectory import read_kitti, write_kitti


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train-poses", nargs="+", required=True, help="KITTI pose files of the training sequences")
    p.add_argument("--frames", type=int, required=True, help="number of poses to write")
    p.add_argument("--kind", choices=["constant", "zero"], default="constant")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    if a.kind == "zero":
        poses = zero_motion(a.frames)
    else:
        step = mean_step_length([read_kitti(f) for f in a.train_poses])
        print(f"mean training step: {step:.4f} m")
        poses = constant_motion(a.frames, step)
    write_kitti(a.out, poses)
    print(f"{len(poses)} poses written to {a.out}")


if __name__ == "__main__":
    main()
