"""``ramvo prepare``: build or validate the preprocessing caches of a KITTI-layout dataset."""

from __future__ import annotations

import argparse
import os


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, metavar="ROOT",
                        help="dataset root holding sequences/XX/image_0 (and optionally poses/)")
    parser.add_argument("--sequences", nargs="+", metavar="XX",
                        help="sequences to prepare (default: every sequence of ROOT)")
    parser.add_argument("--cache", metavar="DIR",
                        help="cache folder (default: $RAMVO_CACHE, else $XDG_CACHE_HOME/ramvo, else ~/.cache/ramvo)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                        help="preprocessing threads (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true", help="do not show the progress bar")


def _size(nbytes: int) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if nbytes < 1000 or unit == "GB":
            return f"{nbytes:.0f} {unit}" if unit == "B" else f"{nbytes:.1f} {unit}"
        nbytes /= 1000  # type: ignore[assignment]
    return f"{nbytes} B"  # pragma: no cover


def run(args: argparse.Namespace) -> int:
    from ramvo.data.cache import CacheBuilder, dataset_cache_dir
    from ramvo.data.kitti import list_sequences
    from ramvo.errors import DataError

    if args.workers < 1:
        raise DataError(f"--workers must be at least 1, got {args.workers}")
    available = list_sequences(args.data)
    names = args.sequences or available
    if not names:
        raise DataError(f"{args.data}/sequences holds no sequence (a folder XX with image_0 inside)")
    unknown = [n for n in names if n not in available]
    if unknown:
        raise DataError(
            f"sequence(s) {', '.join(unknown)} not found in {os.path.join(args.data, 'sequences')} "
            f"(available: {', '.join(available) or 'none'})"
        )
    print(f"cache folder: {dataset_cache_dir(args.data, args.cache)}")
    total = 0
    with CacheBuilder(args.data, args.cache, workers=args.workers, progress=not args.no_progress) as builder:
        for name in names:
            cached = builder.build(name)
            total += cached.nbytes
            print(f"{name}: {len(cached)} frames, {_size(cached.nbytes)}, {cached.status}, {cached.path}", flush=True)
    print(f"total: {len(names)} sequence(s), {_size(total)}")
    return 0
