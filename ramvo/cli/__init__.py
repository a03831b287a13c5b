"""The ``ramvo`` command line: a thin layer over the library.

Each subcommand lives in its own module ``ramvo.cli.<name>`` that exposes
``add_arguments(parser)`` and ``run(args) -> int``. Those modules import only
the standard library at the top, so ``ramvo --help`` answers at once; the heavy
imports (torch, OpenCV) happen inside ``run``.

Errors derived from :class:`ramvo.errors.RamvoError` become one line on stderr
and exit status 1; Ctrl-C becomes exit status 130.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import warnings
from typing import Sequence

# name -> (module, one-line help). Order is the order of ``ramvo --help``.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("ramvo.cli.demo", "synthesize data, train the demo config, predict, evaluate (no download)"),
    "synth": ("ramvo.cli.synth", "write a synthetic dataset in the KITTI odometry layout"),
    "prepare": ("ramvo.cli.prepare", "preprocess KITTI frames into a resumable cache"),
    "configs": ("ramvo.cli.configs", "list the model/training configs (paper experiments and demo)"),
    "train": ("ramvo.cli.train", "train a config (hybrid supervised + REINFORCE/PPO)"),
    "predict": ("ramvo.cli.predict", "predict a trajectory from an image folder or a video"),
    "evaluate": ("ramvo.cli.evaluate", "compare trajectories: KITTI t_rel/r_rel, ATE, RPE, plots"),
    "experiment": ("ramvo.cli.experiment", "run a paper table (configs x seeds) and write its results"),
    "plot": ("ramvo.cli.plot", "the paper's figures: glimpses, heatmap, trajectories, training"),
    "bench": ("ramvo.cli.bench", "measure parameters, MACs, latency, throughput, training rate"),
    "calibrate": ("ramvo.cli.calibrate", "fit a checkpoint's output calibration on drives it did not train on"),
    "export": ("ramvo.cli.export", "export a checkpoint to ONNX"),
}

CHECKPOINT_HELP = ("a .pt file from `ramvo train`, or a bundled model name (kitti-subset; synth-gt-road, its "
                   "synthetic pretraining; synth-gt, an earlier pretraining)")
"""The help of every ``--checkpoint``: the names of :data:`ramvo.predict.PRETRAINED`."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ramvo",
        description="RAM-VO: monocular visual odometry with a recurrent attention model.",
    )
    from ramvo import __version__

    parser.add_argument("--version", action="version", version=f"ramvo {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if not args.verbose:
        # FFmpeg (inside OpenCV) prints its own lines for a broken video before ramvo's error;
        # fatal ones only, unless -v. Read when OpenCV first opens a video (cv2 is imported lazily)
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "8")
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(message)s",
        stream=sys.stderr,
    )
    from ramvo.errors import RamvoError

    def one_line(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        """Warnings as one line in the CLI's own voice, not Python's file:line form."""
        print(f"ramvo {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            return int(args._module.run(args) or 0)
    except RamvoError as exc:
        print(f"ramvo {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"ramvo {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
