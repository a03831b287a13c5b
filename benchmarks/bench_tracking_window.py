"""The epipolar engine end to end with two Lucas-Kanade windows, interleaved in one process.

    python benchmarks/bench_tracking_window.py --data $RAMVO_KITTI [--windows 15 11] [--rounds 5] [--json FILE]

Each round predicts KITTI 07 (frames 0-159) with the bundled weights (torch engine, the
threads of ``ramvo predict``) once per window, in alternating order, ``--scale ground`` and
``--scale pair``; frames/s is the sequence's frames over the wall time of
``EpipolarOdometry.predict`` (decoding, both trackings and the forward pass, the engine's
threads). The median over the rounds per window and scale, and the ratio of each window's
median to the first's: a machine's load moves both windows alike, so the ratio is the figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import torch

from ramvo.data.kitti import read_sequence
from ramvo.epipolar import TRACKING, EpipolarOdometry, EpipolarSettings
from ramvo.pipeline import model_threads
from ramvo.predict import Odometry
from ramvo.sources import sequence_camera


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a KITTI-layout root with sequence 07")
    ap.add_argument("--windows", nargs="+", type=int, default=[15, 11])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    seq = read_sequence(args.data, "07")
    camera = sequence_camera(seq)
    torch.set_num_threads(model_threads())
    vo = Odometry.from_pretrained("kitti-subset", camera=camera)
    times: dict[str, list[float]] = {}
    for r in range(args.rounds):
        order = args.windows if r % 2 == 0 else args.windows[::-1]
        for scale in ("ground", "pair"):
            for w in order:
                engine = EpipolarOdometry(vo, camera, EpipolarSettings(tracking=replace(TRACKING, lk_window=w),
                                                                      scale=scale))
                start = time.perf_counter()
                engine.predict(seq.frames)
                fps = len(seq.frames) / (time.perf_counter() - start)
                times.setdefault(f"{scale} {w}", []).append(fps)
                print(f"round {r}: --scale {scale}, window {w}: {fps:.1f} frames/s", flush=True)
    out = {}
    for scale in ("ground", "pair"):
        base = statistics.median(times[f"{scale} {args.windows[0]}"])
        for w in args.windows:
            med = statistics.median(times[f"{scale} {w}"])
            out[f"{scale} {w}"] = {"frames_s": times[f"{scale} {w}"], "median": med, "ratio": med / base}
            print(f"--scale {scale}, window {w}: median {med:.1f} frames/s, {med / base:.2f}x window "
                  f"{args.windows[0]}")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
