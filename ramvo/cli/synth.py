"""``ramvo synth``: write a synthetic street dataset in the KITTI odometry layout.

    ramvo synth --out data/synth --sequences 00 01 --frames 200 --seed 0
    ramvo synth --out data/s07 --sequences 07 --frames 500 --poses kitti-poses/07.txt

Writes ``OUT/sequences/XX/{image_0/NNNNNN.png, calib.txt, times.txt}`` and
``OUT/poses/XX.txt``. The same arguments always give the same files.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write (created if needed)")
    parser.add_argument("--sequences", nargs="+", default=["00"], metavar="XX",
                        help="two-digit sequence names; each gets its own trajectory and street (default 00)")
    parser.add_argument("--frames", type=int, default=200, help="frames per sequence, at least 2 (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="world and trajectory seed, >= 0 (default 0)")
    parser.add_argument("--poses", metavar="FILE", default=None,
                        help="follow this KITTI pose file (its first FRAMES poses) instead of a generated drive")
    parser.add_argument("--workers", type=int, default=2, help="rendering processes (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run(args: argparse.Namespace) -> int:
    import time

    from ramvo.synth import synthesize

    start = time.perf_counter()
    folders = synthesize(
        args.out,
        args.sequences,
        args.frames,
        seed=args.seed,
        poses_file=args.poses,
        workers=args.workers,
        progress=not args.no_progress,
    )
    elapsed = time.perf_counter() - start
    total = args.frames * len(folders)
    for folder in folders:
        print(folder)
    print(f"wrote {total} frames in {elapsed:.1f} s ({total / max(elapsed, 1e-9):.1f} frames/s)")
    return 0
