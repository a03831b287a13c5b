"""``ramvo synth``: write a synthetic street dataset in the KITTI odometry layout.

    ramvo synth --out data/synth --sequences 00 01 --frames 200 --seed 0
    ramvo synth --out data/s07 --sequences 07 --frames 500 --poses kitti-poses/07.txt
    ramvo synth --out data/wide --calib wide.txt --size 640x240   (another camera)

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
    parser.add_argument("--calib", metavar="FILE", default=None,
                        help="render with these intrinsics instead of KITTI's: a KITTI calib.txt (its P0 line) or "
                             "one line 'fx fy cx cy' in pixels; written to each sequence's calib.txt")
    parser.add_argument("--size", metavar="WxH", default=None,
                        help="frame size of the --calib camera (default 1241x376, KITTI's)")
    parser.add_argument("--workers", type=int, default=2, help="rendering threads (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run(args: argparse.Namespace) -> int:
    import time

    from ramvo.synth import KITTI_CAMERA, synthesize

    camera = KITTI_CAMERA
    if args.calib is not None:
        from ramvo.data.camera import read_camera

        camera = read_camera(args.calib, parse_size(args.size) if args.size else KITTI_CAMERA.size)
    elif args.size is not None:
        from ramvo.errors import SynthError

        raise SynthError("--size is the frame size of a --calib camera; give --calib FILE with it")
    start = time.perf_counter()
    folders = synthesize(
        args.out,
        args.sequences,
        args.frames,
        seed=args.seed,
        poses_file=args.poses,
        workers=args.workers,
        progress=not args.no_progress,
        camera=camera,
    )
    elapsed = time.perf_counter() - start
    total = args.frames * len(folders)
    for folder in folders:
        print(folder)
    print(f"wrote {total} frames in {elapsed:.1f} s ({total / max(elapsed, 1e-9):.1f} frames/s)")
    return 0


def parse_size(text: str) -> tuple[int, int]:
    """``"640x240"`` -> ``(640, 240)``; a one-line error for anything else."""
    from ramvo.errors import SynthError

    w, sep, h = text.lower().partition("x")
    if not (sep and w.strip().isdigit() and h.strip().isdigit()) or int(w) < 2 or int(h) < 2:
        raise SynthError(f"--size {text!r}: give the frame size as WIDTHxHEIGHT in pixels, e.g. 640x240")
    return int(w), int(h)
