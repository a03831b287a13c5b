"""``ramvo export``: a checkpoint's model as an ONNX file.

    ramvo export --checkpoint runs/ppo-256/checkpoints/best.pt --onnx ramvo.onnx

The graph is the whole recurrent model as it predicts (the glimpse loop
unrolled for each of the K = ``predict_rollouts`` sampled rollouts, their draws
fixed by ``predict_seed`` and stored as constants, the poses averaged; K = 0 is
the policy's means): input ``pair [B, 2, H, W]`` float32 (z-scored frames, any
batch size B), outputs ``pose [B, 6]`` and ``locations [B, K T, 2]`` (and
``log_var [B, 6]`` for an ESP-VO
model: the log-variance of the normalised pose). The output folder is checked
before the export, the file is written atomically, and its outputs are
compared with PyTorch's before it is kept.
"""

from __future__ import annotations

import argparse

from ramvo.cli import CHECKPOINT_HELP


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True,
                        help=CHECKPOINT_HELP)
    parser.add_argument("--onnx", required=True, metavar="FILE", help="the ONNX file to write")
    parser.add_argument("--no-check", action="store_true",
                        help="skip comparing the exported graph with PyTorch (needs onnxruntime)")
    parser.add_argument("--rollouts", type=int, default=None, metavar="K",
                        help="sampled rollouts averaged per pair (default: the checkpoint's predict_rollouts)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the rollouts' draws (default: the checkpoint's predict_seed)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ramvo.fileio import check_distinct, check_output_path

    out = check_output_path(args.onnx, "ONNX file")  # before loading anything
    checkpoint = Path(args.checkpoint)
    check_distinct({"ONNX file": out}, {"checkpoint": checkpoint if checkpoint.is_file() else None})

    from ramvo.export import export_onnx
    from ramvo.predict import Odometry

    vo = Odometry.from_checkpoint(args.checkpoint, rollouts=args.rollouts, seed=args.seed)
    cfg = vo.config
    export_onnx(vo.model, out, check=not args.no_check)
    size = out.stat().st_size / 1e6
    # a whole-image model (DeepVO) looks at no glimpse
    glimpses = 0 if vo.model.whole_image else cfg.glimpses * max(1, cfg.predict_rollouts)
    extra = ", log_var [B, 6]" if vo.has_uncertainty else ""
    print(f"{cfg.name}: wrote {out} ({size:.1f} MB): pair [B, 2, {cfg.height}, {cfg.width}] -> "
          f"pose [B, 6], locations [B, {glimpses}, 2]{extra}")
    return 0
