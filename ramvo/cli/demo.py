"""``ramvo demo``: the whole pipeline on built-in synthetic data, on the CPU."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo-out", help="folder for data, run, predictions and plots")
    p.add_argument("--frames", type=int, default=150, help="frames per synthetic sequence (default 150)")
    p.add_argument("--epochs", type=int, default=None, help="override the demo config's epochs")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic streets and of training (default 0)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="change a field of the demo config (repeatable; `ramvo configs demo` lists them)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from ramvo.demo import format_demo, run_demo

    res = run_demo(args.out, frames=args.frames, epochs=args.epochs, seed=args.seed,
                   overrides=tuple(args.overrides), progress=not args.no_progress)
    print(format_demo(res))
    return 0 if res.beats_constant else 1
