"""Does a model measure the motion between its two frames, or recognise the place?

Every training pair of a run (that has a frame t+2) is predicted four ways: as it is
(frames t, t+1), skipped (t, t+2: twice the motion), static (frame t twice: no motion) and
swapped (t+1, t: the inverse motion, about the negated forward step). A model that measures
motion follows the true forward step of each; one that recognises places predicts all four
alike.

    python scripts/motion_probe.py RUN_DIR [RUN_DIR ...] --data $RAMVO_KITTI [--checkpoint last.pt] [--cache DIR]
        [--json OUT.json]

Each RUN_DIR is a ``ramvo train`` output or a checkpoint file (the bundled weights, say); the
checkpoint's split names the training drives.
Prints a Markdown table: the mean true and predicted forward motion (z, metres) of each way;
``--json`` also writes it, with the command, to a file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ramvo.experiment.motion import WAYS, probe
from ramvo.fileio import write_json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--checkpoint", default="last.pt")
    ap.add_argument("--cache", type=Path, default=None, help="preprocessed-frame cache (default: ramvo's)")
    ap.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the rows to this JSON file")
    args = ap.parse_args()
    rows = []
    print("| run | " + " | ".join(f"{w}: true / predicted z (m)" for w in WAYS) + " |")
    print("|---|" + "---|" * len(WAYS))
    for run in args.runs:
        r = probe(run, args.data, args.checkpoint, args.cache)
        print(f"| {run} | " + " | ".join(f"{r[w][0]:+.3f} / {r[w][1]:+.3f}" for w in WAYS) + " |", flush=True)
        rows.append({"run": str(run), **{w: {"true": r[w][0], "predicted": r[w][1]} for w in WAYS}})
    if args.json is not None:
        write_json(args.json, {"command": "python scripts/motion_probe.py " + " ".join(sys.argv[1:]), "rows": rows})


if __name__ == "__main__":
    main()
