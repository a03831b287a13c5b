"""``ramvo bench``: parameters, MACs, latency, throughput, training rate, memory.

    ramvo bench --config ppo-256 --config ppo-1024 --config deepvo --config classical
    ramvo bench --config ppo-256 --json --no-timing      # counts only, instant
    ramvo bench --config ppo-256 --engine both --stream  # PyTorch and onnxruntime, Odometry.step
    ramvo bench --preprocess --synth                     # the data pipeline

Every config is measured on this machine in the same run, each in its own
process; compare rows of one run as ratios (the clock of a shared machine is
noisy). See ``ramvo.bench`` for what each column means.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", dest="configs", action="append", default=[], metavar="NAME",
                        help="a preset (ppo-256, ...), 'deepvo' or 'classical'; repeatable")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a field of every network config (repeatable), e.g. --set glimpses=4")
    parser.add_argument("--engine", choices=["torch", "onnx", "both"], default="torch",
                        help="torch: PyTorch eager; onnx: onnxruntime on the exported model (default: torch)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="threads for PyTorch, onnxruntime, OpenCV and the matmul reference "
                             "(default: the CPUs available)")
    parser.add_argument("--json", action="store_true", help="print a JSON list, one object per config/engine")
    parser.add_argument("--no-timing", action="store_true", help="counts only: build nothing, time nothing")
    parser.add_argument("--stream", action="store_true",
                        help="also measure Odometry.step frames/s on real KITTI frames, decoding included")
    parser.add_argument("--preprocess", action="store_true",
                        help="frames/s of decoding + preprocessing with 1 and 2 worker threads")
    parser.add_argument("--synth", action="store_true", help="frames/s of the synthetic data generator")
    parser.add_argument("--pipeline", nargs="?", const="kitti-subset", default=None, metavar="CKPT",
                        help="ramvo predict end to end against the model alone, each engine and geometry, "
                             "with the CPU time of each stage (default checkpoint: kitti-subset; frames: "
                             "KITTI 07 or 00 of --data, else generated)")
    parser.add_argument("--data", default=None, metavar="ROOT",
                        help="KITTI-layout folder with sequences/00/image_0 for the rows that read frames "
                             "(default: $RAMVO_KITTI; with neither, generated frames)")
    parser.add_argument("--quick", action="store_true",
                        help="shorter timing loops (>= 5 runs, 0.5 s) for a rough look")


def run(args: argparse.Namespace) -> int:
    from ramvo.bench import (
        CLASSICAL,
        KITTI_ENV,
        NO_KITTI,
        BenchOptions,
        format_table,
        kitti_frames,
        run_bench,
    )
    from ramvo.device import cpu_info
    from ramvo.errors import BenchError

    engines = ("torch", "onnx") if args.engine == "both" else (args.engine,)
    options = BenchOptions(
        threads=args.threads,
        timing=not args.no_timing,
        engines=engines,
        overrides=tuple(args.overrides),
        stream=args.stream,
        kitti_root=args.data,
        **({"latency_runs": 5, "latency_seconds": 0.5, "max_seconds": 5.0, "train_steps": 2}
           if args.quick else {}),
    )
    threads = options.thread_count()
    # the library falls back to generated frames where a folder has none; a folder the user
    # names must hold them
    root = options.root()
    if root is not None and not kitti_frames(root):
        named = f"--data {args.data}" if args.data is not None else f"{KITTI_ENV}={root}"
        raise BenchError(f"{named}: no frames in {root / 'sequences' / '00' / 'image_0'}; give a "
                         "KITTI-layout folder with sequences/00/image_0, or leave it out")
    reads_frames = options.timing and (options.stream or args.preprocess or CLASSICAL in args.configs)

    def progress(message: str) -> None:
        if not args.json:
            print(f"... {message}", file=sys.stderr, flush=True)

    rows = run_bench(args.configs, options, preprocess=args.preprocess and not args.no_timing,
                     synth=args.synth and not args.no_timing, pipeline=args.pipeline, progress=progress)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        if options.timing:
            print(f"# {cpu_info().describe()}, {threads} thread(s); latency at batch 1 (median, min-max); "
                  "floor = GFLOP / matmul GFLOP/s; pairs/s @batch; train = samples/s @batch")
        if reads_frames:
            source = f"KITTI 00 of {root}" if root is not None else f"generated ({NO_KITTI})"
            print(f"# frames: {source}")
        if options.overrides:
            print(f"# every network config with {', '.join(options.overrides)}")
        print(format_table(rows))
    return 0
