"""``ramvo predict``: a trajectory from an image folder or a video.

    ramvo predict --checkpoint kitti-subset --images frames/ --out traj.txt
    ramvo predict --checkpoint kitti-subset --video drive.mp4 --calib calib.txt --out traj.txt

With ``--calib`` each frame is resampled into the camera the model was trained with
before preprocessing (``ramvo.data.camera``); ``--fps`` (or a video's own rate) keeps one
frame in k of a stream about k times faster than the training data, and the trajectory
then has one pose per kept frame.
"""

from __future__ import annotations

import argparse

from ramvo.cli import CHECKPOINT_HELP


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True,
                   help=CHECKPOINT_HELP)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", help="folder of frames (png, jpg, webp), sorted by the number in the name, "
                                      "or a KITTI sequence folder (its image_0)")
    src.add_argument("--video", help="a video file readable by OpenCV")
    p.add_argument("--out", required=True, help="output trajectory file")
    p.add_argument("--calib", default=None, metavar="FILE",
                   help="the frames' camera: a KITTI calib.txt (its P0 line) or one line 'fx fy cx cy' in pixels "
                        "of the frames as given; each frame is then resampled into the model's camera (the "
                        "intrinsics and frame size it was trained with; what is cropped or padded is said). "
                        "Without it frames are only resized, and a warning says so when their size is not "
                        "the model's")
    p.add_argument("--fps", type=float, default=None, metavar="F",
                   help="the frames' rate in Hz (default: a video's own rate; none for images): about k times "
                        "the model's training rate keeps 1 frame in k (the trajectory then has one pose per "
                        "kept frame, pose i = frame k*i); a rate far from it otherwise gets a warning")
    p.add_argument("--format", choices=["kitti", "tum"], default="kitti",
                   help="trajectory format: kitti (12 numbers a line) or tum (time tx ty tz qx qy qz qw; "
                        "the times of times.txt beside the frames, else frame / rate)")
    p.add_argument("--geometry", choices=["learned", "epipolar"], default="learned",
                   help="where rotation and translation direction come from: learned (RAM-VO alone) or "
                        "epipolar (the essential matrix of KLT tracks in the frames' camera, with RAM-VO's "
                        "step lengths in metres; needs the frames' intrinsics: --calib, calib.txt beside "
                        "the frames, or frames of the model's own camera size)")
    p.add_argument("--scale", choices=["pair", "smooth", "ground"], default="pair",
                   help="with --geometry epipolar: each pair's step length is RAM-VO's (pair), RAM-VO's "
                        "speed smoothed over time (smooth), or the road plane seen at the camera's height "
                        "(ground; RAM-VO's where no road plane is found)")
    p.add_argument("--camera-height", type=float, default=None, metavar="M",
                   help="with --scale ground: metres from the camera down to the road (default 1.65, "
                        "KITTI's camera and the synthetic world's)")
    p.add_argument("--prior", choices=["none", "planar"], default="none",
                   help="motion prior on RAM-VO's pairs: none, or planar (each pair's roll and pitch set to "
                        "zero: a camera on a car, whose roll and pitch do not accumulate)")
    p.add_argument("--pairs-out", default=None, metavar="FILE",
                   help="with --geometry epipolar: also write a CSV of each pair (geometry used, tracks, "
                        "inliers, step length)")
    p.add_argument("--glimpses-out", default=None, metavar="FILE",
                   help="also write the glimpse locations (CSV: pair, glimpse, x, y, px, py)")
    p.add_argument("--sigma-out", default=None, metavar="FILE",
                   help="also write the predicted standard deviation of each frame-to-frame pose "
                        "component (CSV; models with an uncertainty head, e.g. espvo-small)")
    p.add_argument("--batch-size", type=int, default=8, metavar="B",
                   help="frame pairs per forward pass (default 8)")
    p.add_argument("--rollouts", type=int, default=None, metavar="K",
                   help="sampled rollouts averaged per pair (0: the policy's means; default: the "
                        "checkpoint's predict_rollouts)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the rollouts' draws (default: the checkpoint's predict_seed)")
    p.add_argument("--engine", choices=["auto", "torch", "onnx"], default="auto",
                   help="inference engine: torch (PyTorch), onnx (onnxruntime on the exported model, CPU "
                        "only, the same poses to 1e-4, faster per frame but about 3 s to export), or auto "
                        "(default: onnx on the CPU for more than 500 frames, else torch)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="where the torch engine runs")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads of the forward pass (default: the CPU cores less one, which decode, "
                        "preprocess and track the next frames meanwhile)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import sys

    from ramvo.pipeline import PredictOptions, run_predict

    summary = run_predict(PredictOptions(
        checkpoint=args.checkpoint, out=args.out, images=args.images, video=args.video, calib=args.calib,
        fps=args.fps, format=args.format, geometry=args.geometry, scale=args.scale,
        camera_height=args.camera_height, prior=args.prior,
        glimpses_out=args.glimpses_out, sigma_out=args.sigma_out, pairs_out=args.pairs_out,
        batch_size=args.batch_size, rollouts=args.rollouts, seed=args.seed, engine=args.engine,
        device=args.device, progress=not args.no_progress, threads=args.threads,
    ))
    for note in summary.notes:
        print(f"ramvo predict: {note}", file=sys.stderr)
    print(summary.message)
    return 0
