"""``ramvo train``: train a config on a dataset split."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="config name (see `ramvo configs`)")
    p.add_argument("--data", required=True, help="dataset root in the KITTI odometry layout")
    p.add_argument("--split", default="paper", help="split preset: paper, shared-subset, loo-00/02/05/07 (leave one sequence of "
                   "the shared subset out), synthetic, or one written out: train=00,02,05:val=07[:test=...] (default paper)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, logs, TensorBoard)")
    p.add_argument("--epochs", type=int, default=None, help="override the config's number of epochs")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field (repeatable), e.g. --set lr=3e-4")
    p.add_argument("--resume", action="store_true", help="continue the training in --out exactly")
    p.add_argument("--init-from", default=None, metavar="CKPT",
                   help="start from the weights of another checkpoint (fine-tuning), or of a bundled "
                        "model (kitti-subset)")
    p.add_argument("--rehearse", default=None, metavar="DIR",
                   help="a KITTI-layout folder of other drives (e.g. a pretraining's synthetic streets) that the "
                        "config's rehearse share of every epoch is drawn from")
    p.add_argument("--rehearse-drives", default=None, metavar="A,B",
                   help="which drives of --rehearse (default: every one with ground-truth poses)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"],
                   help="where to train (auto: a CUDA GPU when there is one)")
    p.add_argument("--cache", default=None, help="preprocessing cache folder "
                   "(default: $RAMVO_CACHE, else $XDG_CACHE_HOME/ramvo, else ~/.cache/ramvo)")
    p.add_argument("--deterministic", action="store_true",
                   help="deterministic algorithms and no loader workers (bit-identical resume)")
    p.add_argument("--detect-anomaly", action="store_true", help="torch autograd anomaly detection")
    p.add_argument("--max-batches", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--checkpoint-seconds", type=float, default=120.0, help=argparse.SUPPRESS)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ramvo.configs import get_config
    from ramvo.data.splits import get_split
    from ramvo.fileio import check_output_dir

    # before importing torch, so that a typo fails at once: the config, the data folder, the run folder
    cfg = get_config(args.config, args.overrides)
    get_split(args.split, Path(args.data))
    if args.rehearse:
        from ramvo.data.kitti import list_sequences

        list_sequences(Path(args.rehearse))  # a missing folder fails here
    check_output_dir(Path(args.out), "run folder", create=False)
    if args.resume and args.init_from:
        from ramvo.errors import TrainError

        raise TrainError("--resume continues the run in --out with its own weights, so --init-from "
                         f"{args.init_from} would be ignored; give one of the two")

    from ramvo.predict import resolve_checkpoint
    from ramvo.train.trainer import TrainOptions, train

    opts = TrainOptions(
        data=Path(args.data),
        split=args.split,
        out=Path(args.out),
        epochs=args.epochs,
        resume=args.resume,
        device=args.device,
        cache_dir=Path(args.cache) if args.cache else None,
        progress=not args.no_progress,
        deterministic=args.deterministic,
        detect_anomaly=args.detect_anomaly,
        max_batches_per_epoch=args.max_batches,
        checkpoint_seconds=args.checkpoint_seconds,
        init_from=resolve_checkpoint(args.init_from) if args.init_from else None,
        rehearse=Path(args.rehearse) if args.rehearse else None,
        rehearse_drives=tuple(d.strip() for d in args.rehearse_drives.split(",") if d.strip())
        if args.rehearse_drives else None,
    )
    res = train(cfg, opts)
    print(f"last checkpoint: {res.last_checkpoint}")
    print(f"best checkpoint: {res.best_checkpoint}")
    return 0
