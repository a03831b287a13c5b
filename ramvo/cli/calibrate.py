"""``ramvo calibrate``: fit the output calibration of a checkpoint on drives it did not train on.

    ramvo calibrate --checkpoint CKPT --data ROOT --sequences 00 02 05 --out calibrated.pt

Predicts each drive (KITTI layout, with ground truth), fits a gain per rotation component
(``--axes``; ``--offset`` adds an offset) by least squares of the true on the predicted motion
of every frame pair, and writes the checkpoint with the calibration folded into its target
statistics (``ramvo.calibration``). Fit it on validation drives only: a drive the model
trained on reads better than a new one, and a drive you then test on is no longer a test.
"""

from __future__ import annotations

import argparse

from ramvo.cli import CHECKPOINT_HELP


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True,
                   help=CHECKPOINT_HELP)
    p.add_argument("--data", required=True, help="dataset root in the KITTI odometry layout, with poses/")
    p.add_argument("--sequences", nargs="+", required=True, metavar="XX",
                   help="the drives to fit on (not drives the checkpoint trained on)")
    p.add_argument("--out", required=True, metavar="FILE", help="the calibrated checkpoint to write")
    p.add_argument("--axes", default="rotation", choices=["rotation", "yaw", "all"],
                   help="components that get a gain (default rotation: roll, pitch, yaw)")
    p.add_argument("--offset", action="store_true", help="fit an offset too, not only a gain")
    p.add_argument("--max-frames", type=int, default=None, help="use only the first N frames of each drive")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ramvo.fileio import check_distinct, check_output_path

    out = check_output_path(args.out, "calibrated checkpoint")
    check_distinct({"calibrated checkpoint": out},
                   {"checkpoint": Path(args.checkpoint) if Path(args.checkpoint).is_file() else None})

    import warnings

    from ramvo.calibration import calibrate_checkpoint, fit_calibration, predict_drives, trained_on
    from ramvo.metrics import evaluate
    from ramvo.predict import resolve_checkpoint

    ckpt = resolve_checkpoint(args.checkpoint)
    seen = sorted(set(trained_on(ckpt)) & set(args.sequences))
    if seen:
        warnings.warn(f"the checkpoint trained on {', '.join(seen)} (split names): a drive it trained on reads "
                      "better than a new one, so the calibration fitted there is too weak")
    truths, preds = predict_drives(ckpt, Path(args.data), args.sequences, args.max_frames)
    cal = fit_calibration(truths, preds, args.axes, args.offset)
    calibrate_checkpoint(ckpt, out, cal)
    print(f"calibration on {', '.join(cal.fitted_on)} ({cal.pairs} pairs): {cal.describe()}")
    for d in sorted(truths):  # in-sample: the drives it was fitted on
        before = evaluate(truths[d], preds[d], truncate=True)
        after = evaluate(truths[d], cal.apply_trajectory(preds[d]), truncate=True)
        print(f"  {d} (fitted on): RPE {before.rpe.rot_rmse:.3f} -> {after.rpe.rot_rmse:.3f} deg, "
              f"ATE {before.ate.rmse:.2f} -> {after.ate.rmse:.2f} m")
    print(f"wrote {out}")
    return 0

