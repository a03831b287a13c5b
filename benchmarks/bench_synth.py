"""Speed and realism of the synthetic KITTI-layout generator (``ramvo synth``).

Usage::

    python benchmarks/bench_synth.py [--frames 120] [--workers 1 2] [--seeds 0 1 2 3] [--no-kitti]

Prints:

* the one-time setup (trajectory + world, texture atlas) in seconds;
* frames/s for 1 and 2 worker processes: render + PNG encoding + atomic
  write in a warmed-up pool, and end to end with the pool start-up; the
  one-time setup (trajectory, world, textures) is excluded;
* a single-process CPU breakdown (ms/frame): render, PNG;
* contrast and texture statistics of synthetic frames next to KITTI
  sequence 00 (``--kitti`` or ``$RAMVO_KITTI/sequences/00/image_0``, every 10th frame),
  with the ratio synthetic / KITTI (see :func:`ramvo.synth.image_statistics`).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from ramvo.parallel import fresh_context
from ramvo.synth.dataset import (
    _encode_png,
    _render_job,
    _worker_init,
    _write_sequence,
    image_statistics,
    plan_sequence,
    sequence_renderer,
)

KITTI_ENV = "RAMVO_KITTI"
"""A KITTI odometry root whose sequence 00 the statistics compare with, when --kitti is not given."""
KEYS = ("mean", "std", "gradient", "corners", "features")


def throughput(frames: int, workers: int, seed: int = 0) -> tuple[float, float, float]:
    """``(setup s, steady frames/s, end-to-end frames/s)`` of writing one sequence.

    Steady: render + PNG + atomic write in a warmed-up pool of ``workers``
    processes (one OpenCV thread each). End-to-end: :func:`_write_sequence`
    with its pool start-up and text files, setup (trajectory + world) excluded.
    """
    t0 = time.perf_counter()
    plan = plan_sequence("00", frames, seed)
    setup = time.perf_counter() - t0
    renderer = sequence_renderer(plan, seed)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [
            (k, plan.poses[k], float(plan.exposure[k]), tuple(int(o) for o in plan.noise_offsets[k]), f"{tmp}/{k:06d}.png")
            for k in range(frames)
        ]
        with ProcessPoolExecutor(workers, mp_context=fresh_context(), initializer=_worker_init, initargs=(renderer,)) as pool:
            list(pool.map(_render_job, jobs[: 2 * workers]))  # start and warm up the workers
            t1 = time.perf_counter()
            list(pool.map(_render_job, jobs, chunksize=4))
            steady = frames / (time.perf_counter() - t1)
        t2 = time.perf_counter()
        _write_sequence(Path(tmp), plan, seed, workers, progress=False)
        end_to_end = frames / (time.perf_counter() - t2)
    return setup, steady, end_to_end


def breakdown(frames: int, seed: int = 0) -> dict[str, float]:
    """CPU milliseconds per frame, one process, one OpenCV thread."""
    cv2.setNumThreads(1)
    plan = plan_sequence("00", frames, seed)
    t0 = time.process_time()
    renderer = sequence_renderer(plan, seed)
    atlas = time.process_time() - t0
    imgs = []
    t0 = time.process_time()
    for k in range(frames):
        imgs.append(renderer.render(plan.poses[k], plan.exposure[k], tuple(plan.noise_offsets[k]))[0])
    render = (time.process_time() - t0) / frames
    t0 = time.process_time()
    for img in imgs:
        _encode_png(img)
    png = (time.process_time() - t0) / frames
    return {"atlas_s": atlas, "render_ms": render * 1e3, "png_ms": png * 1e3, "total_ms": (render + png) * 1e3}


def synthetic_stats(seeds: list[int], frames: int = 200, step: int = 20) -> np.ndarray:
    """Mean statistics ``[len(KEYS)]`` over frames ``0, step, ...`` of sequence ``seed`` for each seed."""
    rows = []
    for seed in seeds:
        plan = plan_sequence(f"{seed % 100:02d}", frames, seed)
        r = sequence_renderer(plan, seed)
        for k in range(0, frames, step):
            img = r.render(plan.poses[k], plan.exposure[k], tuple(plan.noise_offsets[k]))[0]
            rows.append([image_statistics(img)[key] for key in KEYS])
    return np.array(rows).mean(axis=0)


def kitti_stats(folder: Path, step: int = 10) -> np.ndarray | None:
    files = sorted(folder.glob("*.webp")) + sorted(folder.glob("*.png"))
    if not files:
        return None
    rows = []
    for f in files[::step]:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        rows.append([image_statistics(img)[key] for key in KEYS])
    return np.array(rows).mean(axis=0)


def _env_kitti() -> Path | None:
    root = os.environ.get(KITTI_ENV)
    return Path(root) / "sequences" / "00" / "image_0" if root else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3], help="seeds for the statistics")
    ap.add_argument("--kitti", type=Path, default=_env_kitti(),
                    help=f"KITTI image_0 folder to compare with (default: ${KITTI_ENV}/sequences/00/image_0)")
    ap.add_argument("--no-kitti", action="store_true", help="skip the statistics")
    args = ap.parse_args()

    for w in args.workers:
        setup, steady, end = throughput(args.frames, w)
        print(
            f"workers={w}: {steady:.1f} frames/s at 1241x376, render + PNG + atomic write"
            f" ({end:.1f} frames/s with pool start-up; one-time setup {setup:.2f} s excluded)"
        )
    b = breakdown(min(args.frames, 40))
    print(
        f"one process, CPU time: render {b['render_ms']:.1f} ms + PNG {b['png_ms']:.1f} ms = {b['total_ms']:.1f} ms/frame"
        f" ({1e3 / b['total_ms']:.1f} frames/s per core); atlas {b['atlas_s']:.2f} s"
    )
    if args.no_kitti:
        return
    syn = synthetic_stats(args.seeds)
    kit = kitti_stats(args.kitti) if args.kitti is not None else None
    if kit is None:
        print(f"no KITTI frames to compare with: give --kitti or set {KITTI_ENV}" if args.kitti is None
              else f"no KITTI frames in {args.kitti}")
    print(f"{'statistic':<10} {'synthetic':>10} {'KITTI 00':>10} {'ratio':>7}")
    for i, key in enumerate(KEYS):
        if kit is None:
            print(f"{key:<10} {syn[i]:>10.2f}")
        else:
            print(f"{key:<10} {syn[i]:>10.2f} {kit[i]:>10.2f} {syn[i] / kit[i]:>7.2f}")


if __name__ == "__main__":
    main()
