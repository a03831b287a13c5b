"""Throughput of frame decoding + preprocessing (the work of ``ramvo prepare``).

Usage::

    python benchmarks/bench_preprocess.py [--data ROOT (default: $RAMVO_KITTI)] [--sequences 00 02] [--frames 600] [--repeats 3]

Prints frames/s with 1 and 2 worker processes (pool start-up excluded, chunks
of :data:`ramvo.data.cache.CHUNK_SIZE` frames, as in the cache builder) and a
single-process breakdown of the time per frame: decode, resize, CLAHE.
Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from ramvo.data.cache import CHUNK_SIZE
from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import (
    INTERPOLATIONS,
    PreprocessSettings,
    load_gray,
    preprocess,
)
from ramvo.parallel import fresh_context, init_worker

KITTI_ENV = "RAMVO_KITTI"
"""The KITTI odometry root read when --data is not given."""


def _chunk(paths: list[str]) -> int:
    settings = PreprocessSettings()
    total = 0
    for p in paths:
        total += int(preprocess(load_gray(p), settings)[0, 0])
    return total


def throughput(paths: list[Path], workers: int, repeats: int) -> float:
    """Best frames/s over ``repeats`` passes with ``workers`` processes."""
    chunks = [[str(p) for p in paths[i : i + CHUNK_SIZE]] for i in range(0, len(paths), CHUNK_SIZE)]
    best = 0.0
    with ProcessPoolExecutor(max_workers=workers, mp_context=fresh_context(), initializer=init_worker) as pool:
        list(pool.map(_chunk, chunks[:workers]))  # start the workers and warm them up
        for _ in range(repeats):
            t0 = time.perf_counter()
            list(pool.map(_chunk, chunks))
            best = max(best, len(paths) / (time.perf_counter() - t0))
    return best


def breakdown(paths: list[Path]) -> dict[str, float]:
    """Mean milliseconds per frame of each stage, one process, one OpenCV thread."""
    cv2.setNumThreads(1)
    s = PreprocessSettings()
    clahe = cv2.createCLAHE(clipLimit=s.clahe_clip, tileGridSize=(s.clahe_tiles, s.clahe_tiles))
    times = {"read file": 0.0, "decode": 0.0, "resize": 0.0, "clahe": 0.0}
    for p in paths:
        t0 = time.perf_counter()
        data = np.fromfile(p, dtype=np.uint8)
        t1 = time.perf_counter()
        gray = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
        t2 = time.perf_counter()
        small = cv2.resize(gray, (s.width, s.height), interpolation=INTERPOLATIONS[s.interpolation])
        t3 = time.perf_counter()
        clahe.apply(small)
        t4 = time.perf_counter()
        times["read file"] += t1 - t0
        times["decode"] += t2 - t1
        times["resize"] += t3 - t2
        times["clahe"] += t4 - t3
    return {k: 1000.0 * v / len(paths) for k, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=os.environ.get(KITTI_ENV),
                        help=f"KITTI odometry root (default: ${KITTI_ENV})")
    parser.add_argument("--sequences", nargs="+", default=["00", "05"])
    parser.add_argument("--frames", type=int, default=600, help="frames per pass (at most)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.data is None:
        parser.error(f"no KITTI folder: give --data ROOT or set {KITTI_ENV}")

    paths: list[Path] = []
    for name in args.sequences:
        paths += read_sequence(args.data, name).frames
    paths = paths[: args.frames]
    kinds = sorted({p.suffix for p in paths})
    print(f"{len(paths)} frames ({', '.join(kinds)}) of {args.data}, sequences {' '.join(args.sequences)}")
    print(f"{'workers':>8} {'frames/s':>10}")
    for workers in (1, 2):
        print(f"{workers:>8} {throughput(paths, workers, args.repeats):>10.1f}")
    stages = breakdown(paths)
    total = sum(stages.values())
    print("time per frame, 1 process:")
    for name, ms in stages.items():
        print(f"  {name:<10} {ms:6.2f} ms  {100 * ms / total:5.1f} %")
    print(f"  {'total':<10} {total:6.2f} ms  ({1000 / total:.0f} frames/s)")


if __name__ == "__main__":
    main()
