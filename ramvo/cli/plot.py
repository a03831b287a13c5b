"""``ramvo plot``: the paper's figures.

    ramvo plot glimpses --checkpoint C --images DIR [--frame K] --out PNG [--gif OUT.gif --frames N]
    ramvo plot heatmap --checkpoint C --images DIR --out PNG
    ramvo plot trajectories --gt GT --pred NAME=FILE [--pred NAME=FILE ...] --out PNG
    ramvo plot training --run RUN --out PNG

``--images`` is a folder of frames sorted by the number in their names, or a
KITTI sequence folder (its ``image_0`` is used).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ramvo.cli import CHECKPOINT_HELP


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="figure", metavar="FIGURE", required=True)

    g = sub.add_parser("glimpses", help="the glimpses of one frame pair drawn on its first frame (Figs. 1, 7)",
                       description="The glimpse locations and their three scales drawn on frame K, where the "
                                   "model looks to estimate the motion from frame K to K+1.")
    _model_source(g)
    g.add_argument("--frame", type=int, default=0, metavar="K", help="draw the pair (K, K+1) (default 0)")
    g.add_argument("--out", required=True, help="output figure: PNG, or PDF, SVG or JPEG by the name's suffix")
    g.add_argument("--gif", default=None, metavar="OUT.gif", help="also an animated GIF of the pairs from K on")
    g.add_argument("--frames", type=int, default=20, metavar="N", help="pairs in the GIF (default 20)")
    g.add_argument("--fps", type=float, default=4.0, help="GIF frames per second (default 4)")
    g.set_defaults(_figure=_glimpses)

    h = sub.add_parser("heatmap", help="where the policy looks over a whole sequence (Fig. 8)",
                       description="Heatmap of the glimpse centres chosen by the policy over every pair "
                                   "of a sequence, over its first frame.")
    _model_source(h)
    h.add_argument("--out", required=True, help="output figure: PNG, or PDF, SVG or JPEG by the name's suffix")
    h.add_argument("--max-frames", type=int, default=None, metavar="N", help="only the first N frames")
    h.set_defaults(_figure=_heatmap)

    t = sub.add_parser("trajectories", help="ground truth and predictions seen from above (Fig. 9)",
                       description="Top view (x right, z forward) of a ground truth and predicted trajectories "
                                   "(KITTI format), each expressed relative to its first pose.")
    t.add_argument("--gt", required=True, help="ground-truth trajectory (KITTI format)")
    t.add_argument("--pred", action="append", required=True, metavar="NAME=FILE",
                   help="a predicted trajectory and its legend name (repeatable); FILE alone uses its stem")
    t.add_argument("--out", required=True, help="output figure: PNG, or PDF, SVG or JPEG by the name's suffix")
    t.add_argument("--title", default="", help="figure title")
    t.set_defaults(_figure=_trajectories)

    r = sub.add_parser("training", help="losses, reward, policy std and validation metrics of a run",
                       description="Training curves from a run folder's history.jsonl.")
    r.add_argument("--run", required=True, help="run folder of `ramvo train` (or its history.jsonl)")
    r.add_argument("--out", required=True, help="output figure: PNG, or PDF, SVG or JPEG by the name's suffix")
    r.add_argument("--title", default=None, help="figure title (default: the run folder's name)")
    r.set_defaults(_figure=_training)


def _model_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", required=True,
                   help=CHECKPOINT_HELP)
    p.add_argument("--images", required=True, help="folder of frames, or a KITTI sequence folder")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="where the model runs")


def run(args: argparse.Namespace) -> int:
    from ramvo.fileio import check_distinct, check_output_path

    outputs = [check_output_path(args.out, "figure")]
    if getattr(args, "gif", None):
        outputs.append(check_output_path(args.gif, "GIF"))
    checkpoint = Path(args.checkpoint) if getattr(args, "checkpoint", None) else None
    inputs: dict[str, Any] = {
        "checkpoint": checkpoint if checkpoint is not None and checkpoint.is_file() else None,
        "ground truth": getattr(args, "gt", None),
        "prediction": [p.split("=", 1)[-1] for p in getattr(args, "pred", None) or []],
        "training history": getattr(args, "run", None),
    }
    if getattr(args, "images", None):  # listed once, here; the model figures read args._frame_files
        from ramvo.data.kitti import read_image_folder

        args._frame_files = inputs["input frame"] = read_image_folder(args.images)
    check_distinct({"figure": args.out, "GIF": getattr(args, "gif", None)}, inputs)
    args._figure(args)
    for path in outputs:
        print(f"wrote {path}")
    return 0


# ---------------------------------------------------------------- model figures


def _attention_model(checkpoint: str, device: str) -> Any:
    from ramvo.errors import PlotError
    from ramvo.predict import Odometry

    vo = Odometry.from_checkpoint(checkpoint, device=device)
    if vo.model.whole_image:
        raise PlotError(f"checkpoint {checkpoint} is a {vo.config.model!r} model, which has no glimpses; "
                        "give a RAM-VO checkpoint")
    return vo


def _model_frame(path: Path, vo: Any) -> Any:
    """Frame ``path`` as the model sees it (resized and equalised, uint8 [H, W])."""
    from ramvo.data.preprocess import load_gray, preprocess

    return preprocess(load_gray(path), vo.settings)


DISPLAY_WIDTH = 1000
"""Frames narrower than this (in pixels) are enlarged by an integer factor in the glimpse figures."""


def _glimpses(args: argparse.Namespace) -> None:
    import numpy as np

    from ramvo.errors import PlotError
    from ramvo.plots.glimpses import plot_glimpses

    frames = args._frame_files
    k = args.frame
    if not 0 <= k < len(frames) - 1:
        raise PlotError(f"--frame {k} is out of range: {args.images} has {len(frames)} frames, "
                        f"so K goes from 0 to {len(frames) - 2} (the pair K, K+1)")
    n = 1
    if args.gif:
        if args.frames < 1:
            raise PlotError(f"--frames must be at least 1 (got {args.frames})")
        if args.fps <= 0:
            raise PlotError(f"--fps must be positive (got {args.fps})")
        n = min(args.frames, len(frames) - 1 - k)
    vo = _attention_model(args.checkpoint, args.device)
    cfg = vo.config
    pred = vo.predict(frames[k:k + n + 1], batch_size=8)
    assert pred.locations is not None
    name = Path(args.images).name

    # small model inputs are drawn enlarged (the figure is one pixel per frame pixel)
    zoom = max(1, round(DISPLAY_WIDTH / cfg.width))
    sizes = ", ".join(str(cfg.patch * 2**s) for s in range(cfg.scales))

    def draw(i: int, out: Path) -> None:
        frame = _model_frame(frames[k + i], vo)
        if zoom > 1:
            frame = np.kron(frame, np.ones((zoom, zoom), dtype=frame.dtype))
        plot_glimpses(frame, pred.locations[i], out, patch=cfg.patch * zoom, scales=cfg.scales,
                      title=f"{name}: frame {k + i} (pair {k + i}, {k + i + 1}), {len(pred.locations[i])} "
                            f"glimpses of {sizes} px")

    draw(0, Path(args.out))
    if args.gif:
        _write_gif(draw, n, Path(args.gif), args.fps)


def _write_gif(draw: Any, n: int, out: Path, fps: float) -> None:
    """Animated GIF of the ``n`` figures that ``draw(i, png_path)`` renders, looping."""
    import tempfile

    from PIL import Image

    from ramvo.fileio import atomic_path

    with tempfile.TemporaryDirectory(prefix="ramvo-gif-") as tmp:
        pngs = [Path(tmp) / f"{i:05d}.png" for i in range(n)]
        for i, png in enumerate(pngs):
            draw(i, png)
        images = [Image.open(p).convert("RGB") for p in pngs]
        size = images[0].size
        images = [im if im.size == size else im.resize(size) for im in images]
        with atomic_path(out) as target:
            images[0].save(target, format="GIF", save_all=True, append_images=images[1:],
                           duration=int(round(1000 / fps)), loop=0)


def _heatmap(args: argparse.Namespace) -> None:
    from ramvo.errors import PlotError
    from ramvo.plots.glimpses import plot_heatmap

    frames = args._frame_files
    if args.max_frames is not None:
        if args.max_frames < 2:
            raise PlotError(f"--max-frames must be at least 2 (got {args.max_frames})")
        frames = frames[:args.max_frames]
    vo = _attention_model(args.checkpoint, args.device)
    pred = vo.predict(frames, batch_size=16, progress=len(frames) > 200, total=len(frames))
    assert pred.locations is not None
    cfg = vo.config
    pairs = pred.locations.shape[0]
    placed = cfg.first_location == "policy"  # the policy places the first glimpse too
    rollouts = pred.locations.shape[1] // max(1, cfg.glimpses)
    of = f" x {rollouts} rollouts" if rollouts > 1 else ""
    if placed or cfg.glimpses == 1:
        what = f"all {cfg.glimpses} glimpses{of} over {pairs} pairs (policy {cfg.policy})"
    else:
        what = (f"glimpses 2-{cfg.glimpses}{of} over {pairs} pairs (policy {cfg.policy}; the first glimpse, "
                f"{cfg.first_location}, is left out)")
    plot_heatmap(pred.locations, cfg.height, cfg.width, args.out, background=_model_frame(frames[0], vo),
                 title=f"{Path(args.images).name}: {what}", glimpses=cfg.glimpses,
                 skip_first=not placed and cfg.glimpses > 1)


# ---------------------------------------------------------------- other figures


def _parse_pred(spec: str) -> tuple[str, Path]:
    name, sep, file = spec.partition("=")
    if not sep:
        return Path(spec).stem, Path(spec)
    if not name or not file:
        from ramvo.errors import PlotError

        raise PlotError(f"--pred {spec!r} must be NAME=FILE (e.g. --pred RAM-VO=pred/07.txt) or FILE")
    return name, Path(file)


def _trajectories(args: argparse.Namespace) -> None:
    from ramvo.errors import PlotError
    from ramvo.plots.trajectories import plot_trajectories
    from ramvo.geometry import rebase
    from ramvo.trajectory import read_kitti

    def load(path: Path, what: str) -> Any:
        if not path.exists():
            raise PlotError(f"{what} {path} does not exist")
        poses = read_kitti(path)
        return rebase(poses)

    gt = load(Path(args.gt), "--gt")
    preds: dict[str, Any] = {}
    for spec in args.pred:
        name, path = _parse_pred(spec)
        if name in preds:
            raise PlotError(f"--pred name {name!r} is given twice; name each prediction differently")
        preds[name] = load(path, f"--pred {name}:")
    plot_trajectories(gt, preds, args.out, title=args.title)


def _training(args: argparse.Namespace) -> None:
    from ramvo.plots.training import plot_training, read_history

    history = read_history(args.run)
    run = Path(args.run)
    title = args.title if args.title is not None else (run.parent.name if run.is_file() else run.resolve().name)
    plot_training(history, args.out, title=title)
