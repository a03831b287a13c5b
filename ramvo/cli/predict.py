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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True,
                   help="a .pt file from `ramvo train`, or a bundled model name (kitti-subset)")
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
    p.add_argument("--format", choices=["kitti", "tum"], default="kitti")
    p.add_argument("--glimpses-out", default=None, metavar="FILE",
                   help="also write the glimpse locations (CSV: pair, glimpse, x, y, px, py)")
    p.add_argument("--sigma-out", default=None, metavar="FILE",
                   help="also write the predicted standard deviation of each frame-to-frame pose "
                        "component (CSV; models with an uncertainty head, e.g. espvo-small)")
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--rollouts", type=int, default=None, metavar="K",
                   help="sampled rollouts averaged per pair (0: the policy's means; default: the "
                        "checkpoint's predict_rollouts)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the rollouts' draws (default: the checkpoint's predict_seed)")
    p.add_argument("--engine", choices=["torch", "onnx"], default="torch")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from ramvo.errors import PredictError
    from ramvo.fileio import check_distinct, check_output_path

    out = check_output_path(args.out, "trajectory")
    gl = check_output_path(args.glimpses_out, "glimpse file") if args.glimpses_out else None
    sig = check_output_path(args.sigma_out, "uncertainty file") if args.sigma_out else None
    if args.batch_size < 1:
        raise PredictError("--batch-size must be at least 1")
    if args.rollouts is not None and not 0 <= args.rollouts <= 1024:
        raise PredictError(f"--rollouts must be between 0 and 1024 (got {args.rollouts})")
    if args.seed is not None and args.seed < 0:
        raise PredictError(f"--seed must be at least 0 (got {args.seed})")
    if args.fps is not None and not 0 < args.fps < float("inf"):
        raise PredictError(f"--fps must be a positive number of frames per second (got {args.fps})")

    # the input is checked before the (slow) model load
    frames = None
    if args.images:
        from ramvo.data.kitti import read_image_folder

        frames = read_image_folder(Path(args.images))
        if len(frames) < 2:
            raise PredictError(f"image folder {args.images} holds {len(frames)} frame; "
                               "at least 2 are needed to estimate motion")
    else:
        _check_video(Path(args.video))
    checkpoint = Path(args.checkpoint)
    check_distinct({"trajectory": out, "glimpse file": gl, "uncertainty file": sig},
                   {"checkpoint": checkpoint if checkpoint.is_file() else None,
                    "input frame": frames, "video": args.video, "calibration file": args.calib})

    camera = None
    if args.calib is not None:
        from ramvo.data.camera import read_calib

        camera = read_calib(args.calib, _first_size(frames, args.video))

    from ramvo.predict import Odometry, iter_video, video_frame_count, video_rate

    fps = args.fps
    if fps is None and args.video:
        fps = video_rate(args.video)  # None when the video does not say

    if args.engine == "onnx":
        from ramvo.export import OnnxOdometry

        vo = OnnxOdometry.from_checkpoint(args.checkpoint, device=args.device, rollouts=args.rollouts,
                                          seed=args.seed, camera=camera)
    else:
        vo = Odometry.from_checkpoint(args.checkpoint, device=args.device, rollouts=args.rollouts,
                                      seed=args.seed, camera=camera)
    if sig is not None and not vo.has_uncertainty:
        raise PredictError(f"--sigma-out: the model of {args.checkpoint} predicts no uncertainty "
                           "(train a config with uncertainty=true, e.g. espvo-small)")
    decoded = [0]
    if frames is not None:
        total = len(frames)
        source = frames
    else:
        total = video_frame_count(args.video)
        source = _counted(iter_video(args.video), decoded)
    try:
        pred = vo.predict(source, batch_size=args.batch_size, progress=not args.no_progress, total=total, fps=fps)
    except PredictError as exc:
        if args.video:  # name the video: its frames have no file names of their own
            raise PredictError(f"video {args.video}: {exc}") from None
        raise
    if args.video and total and decoded[0] < total:
        print(f"ramvo predict: warning: video {args.video} announces {total} frames but only "
              f"{decoded[0]} could be decoded (a truncated or damaged file?)", file=sys.stderr)

    from ramvo.trajectory import save_trajectory

    assert pred.indices is not None
    timestamps = pred.indices / (fps or vo.model_fps) if args.format == "tum" else None
    save_trajectory(out, pred.poses, args.format, timestamps=timestamps)
    if gl is not None and pred.locations is not None:
        write_glimpses(gl, pred.locations, vo.config.height, vo.config.width)
    if sig is not None and pred.sigma is not None:
        write_sigma(sig, pred.sigma)
    k = int(pred.indices[1] - pred.indices[0])
    kept = f" (1 frame in {k} kept: pose i is frame {k}i)" if k > 1 else ""
    print(f"{len(pred.poses)} poses written to {out}{kept}")
    return 0


def _first_size(frames, video) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """``(width, height)`` of the first frame of the image folder ``frames`` or of ``video``."""
    if frames is not None:
        from ramvo.data.preprocess import load_gray

        first = load_gray(frames[0])
    else:
        from ramvo.predict import iter_video

        decoded = iter_video(video)
        try:
            first = next(decoded)
        finally:
            decoded.close()
    return first.shape[1], first.shape[0]


def _counted(frames, count):  # type: ignore[no-untyped-def]
    """Yield ``frames``, counting them in ``count[0]``."""
    for frame in frames:
        count[0] += 1
        yield frame


def _check_video(path) -> None:  # type: ignore[no-untyped-def]
    import cv2

    from ramvo.errors import PredictError

    if path.is_dir():
        raise PredictError(f"video {path} is a folder; give a video file, or --images for a folder of frames")
    if not path.exists():
        raise PredictError(f"video {path} does not exist")
    if not path.is_file():
        raise PredictError(f"video {path} is not a regular file; give a video file")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise PredictError(f"cannot open video {path} (unsupported format or not a video)")
    finally:
        cap.release()


def write_glimpses(path, locations, height: int, width: int) -> None:  # type: ignore[no-untyped-def]
    """CSV of glimpse locations: normalised (x, y) in [-1, 1] and pixel centres."""
    import torch

    from ramvo.fileio import atomic_open
    from ramvo.model.glimpse import location_to_pixels

    px = location_to_pixels(torch.as_tensor(locations), height, width).numpy()
    with atomic_open(path) as fh:
        fh.write("pair,glimpse,x,y,px,py\n")
        for i in range(locations.shape[0]):
            for t in range(locations.shape[1]):
                x, y = locations[i, t]
                fh.write(f"{i},{t},{x:.6f},{y:.6f},{px[i, t, 0]:.1f},{px[i, t, 1]:.1f}\n")


def write_sigma(path, sigma) -> None:  # type: ignore[no-untyped-def]
    """CSV of the predicted standard deviations of each pair's relative pose (radians, metres)."""
    from ramvo.fileio import atomic_open

    with atomic_open(path) as fh:
        fh.write("pair,roll,pitch,yaw,x,y,z\n")
        for i, row in enumerate(sigma):
            fh.write(f"{i}," + ",".join(f"{v:.6g}" for v in row) + "\n")
