"""``ramvo evaluate``: compare predicted trajectories with the ground truth.

One pair: ``--gt GT --pred PRED``. Several pairs: repeat ``--gt``/``--pred``
(paired in order), or give ``--gt-dir`` and ``--pred-dir``; a prediction
``00_ppo_1024.txt`` is matched to the ground truth ``00.txt`` by its stem or by
its leading sequence number.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

_LEADING_NUMBER = re.compile(r"^(\d+)")
HEADLINE = (
    ("t_rel", "t_rel[%]", ".3f"),
    ("r_rel", "r_rel[deg/100m]", ".3f"),
    ("ate", "ATE[m]", ".3f"),
    ("rpe_trans", "RPE_trans[m]", ".4f"),
    ("rpe_rot", "RPE_rot[deg]", ".4f"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gt", action="append", default=[], metavar="GT",
                        help="ground-truth trajectory file (repeat for several pairs)")
    parser.add_argument("--pred", action="append", default=[], metavar="PRED",
                        help="predicted trajectory file, paired with the --gt of the same rank")
    parser.add_argument("--gt-dir", metavar="DIR", help="folder of ground-truth files (with --pred-dir)")
    parser.add_argument("--pred-dir", metavar="DIR",
                        help="folder of predictions, matched to --gt-dir files by stem or leading number")
    parser.add_argument("--format", choices=("kitti", "tum"), default="kitti", help="file format (default kitti)")
    parser.add_argument("--align", choices=("se3", "sim3", "none"), default="se3",
                        help="alignment for ATE (default se3); t_rel/r_rel and RPE are never aligned")
    parser.add_argument("--truncate", action="store_true",
                        help="when lengths differ, compare pose k with pose k over the shorter length")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    parser.add_argument("--plot", metavar="DIR", help="write top-view and error-per-length PNGs to DIR")


# ---------------------------------------------------------------- pairing


def _sequence_key(stem: str) -> str | None:
    m = _LEADING_NUMBER.match(stem)
    return m.group(1) if m else None


def match_dirs(gt_dir: Path, pred_dir: Path) -> list[tuple[Path, Path]]:
    """Pairs ``(gt, pred)`` of ``*.txt`` files, matched by stem or leading number."""
    from ramvo.errors import RamvoError

    for d, opt in ((gt_dir, "--gt-dir"), (pred_dir, "--pred-dir")):
        if not d.exists():
            raise RamvoError(f"{opt} {d} does not exist; check the path")
        if not d.is_dir():
            raise RamvoError(f"{opt} {d} is not a folder; use --gt/--pred for single files")
    gts = {p.stem: p for p in sorted(gt_dir.glob("*.txt")) if p.is_file()}
    if not gts:
        raise RamvoError(f"--gt-dir {gt_dir} holds no .txt file")
    preds = [p for p in sorted(pred_dir.glob("*.txt")) if p.is_file()]
    if not preds:
        raise RamvoError(f"--pred-dir {pred_dir} holds no .txt file")
    by_number: dict[int, Path] = {int(s): p for s, p in gts.items() if s.isdigit()}
    pairs: list[tuple[Path, Path]] = []
    for pred in preds:
        gt = gts.get(pred.stem)
        if gt is None:
            key = _sequence_key(pred.stem)
            if key is not None:
                gt = gts.get(key) or by_number.get(int(key))
        if gt is None:
            logger.warning("no ground truth in %s for %s; skipped", gt_dir, pred.name)
            continue
        pairs.append((gt, pred))
    if not pairs:
        raise RamvoError(
            f"no prediction in {pred_dir} matches a ground-truth file of {gt_dir} "
            "(name predictions like 00.txt or 00_run.txt)"
        )
    return pairs


def _pairs(args: argparse.Namespace) -> list[tuple[Path, Path]]:
    from ramvo.errors import RamvoError

    if args.gt_dir or args.pred_dir:
        if args.gt or args.pred:
            raise RamvoError("give either --gt/--pred files or --gt-dir/--pred-dir folders, not both")
        if not (args.gt_dir and args.pred_dir):
            raise RamvoError("--gt-dir and --pred-dir go together; give both")
        return match_dirs(Path(args.gt_dir), Path(args.pred_dir))
    if not args.gt and not args.pred:
        raise RamvoError("nothing to evaluate: give --gt GT --pred PRED (or --gt-dir and --pred-dir)")
    if len(args.gt) != len(args.pred):
        raise RamvoError(
            f"{len(args.gt)} --gt but {len(args.pred)} --pred; they are paired in order, give as many of each"
        )
    return [(Path(g), Path(p)) for g, p in zip(args.gt, args.pred)]


# ---------------------------------------------------------------- text output


def format_text(dicts: list[dict[str, Any]], mean: dict[str, Any] | None) -> str:
    """Readable summary table, per-length tables and notes."""
    from ramvo.tables import format_number, text_table

    header = ["pair", "poses"] + [h for _, h, _ in HEADLINE]
    rows = []
    for d in dicts:
        rows.append([f"{d['gt']} vs {d['pred']}", str(d["n_poses"])]
                    + [format_number(d[k], s) for k, _, s in HEADLINE])
    if mean is not None:
        rows.append([f"mean ({mean['n_pairs']} pairs)", ""] + [format_number(mean[k], s) for k, _, s in HEADLINE])
    out = [f"ATE after {dicts[0]['align']} alignment; t_rel, r_rel and RPE (delta 1 frame) without alignment",
           text_table(header, rows)]
    for d in dicts:
        out.append("")
        if d["truncated"]:
            out.append(
                f"{d['gt']} has {d['n_gt']} poses, {d['pred']} {d['n_pred']}: "
                f"compared the first {d['n_poses']} (--truncate)"
            )
        if d["align"] == "sim3":
            out.append(f"Sim(3) scale of {d['pred']}: {d['scale']:.4f}")
        out.append(f"per segment length, {d['pred']} ({d['gt_length_m']:.1f} m path, "
                   f"{d['n_segments']} segments):")
        prow = [[f"{p['length']:g}", str(p["n_segments"]), format_number(p["t_rel"], ".3f"),
                 format_number(p["r_rel"], ".3f")] for p in d["per_length"]]
        out.append(text_table(["length[m]", "segments", "t_rel[%]", "r_rel[deg/100m]"], prow))
        if d.get("note"):
            out.append(d["note"])
    return "\n".join(out)


# ---------------------------------------------------------------- run


def _plot_names(pairs: list[tuple[Path, Path]]) -> list[str]:
    stems = [p.stem for _, p in pairs]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i:02d}_{s}" for i, s in enumerate(stems)]


def run(args: argparse.Namespace) -> int:
    from ramvo.fileio import atomic_open, check_output_dir
    from ramvo.metrics import evaluate, summarize
    from ramvo.trajectory import load_trajectory

    pairs = _pairs(args)
    # checked now, created only once every pair is evaluated: a bad input leaves no empty folder
    plot_dir = check_output_dir(args.plot, "--plot folder", create=False) if args.plot else None

    results, loaded = [], []
    for gt_path, pred_path in pairs:  # every pair is read and evaluated before anything is written
        gt = load_trajectory(gt_path, args.format)
        pred = load_trajectory(pred_path, args.format)
        results.append(evaluate(gt.poses, pred.poses, align=args.align, truncate=args.truncate,
                                gt_name=gt_path.name, pred_name=pred_path.name))
        loaded.append((gt, pred))
    plots: list[str] = []
    if plot_dir is not None:
        from ramvo.plots.evaluation import plot_segment_errors, plot_top_view

        check_output_dir(plot_dir, "--plot folder")  # creates it
        for (gt_path, pred_path), name, res, (gt, pred) in zip(pairs, _plot_names(pairs), results, loaded):
            n = res.n_poses
            title = f"{pred_path.name} vs {gt_path.name}"
            plots.append(str(plot_top_view(gt.poses[:n], pred.poses[:n], plot_dir / f"{name}_trajectory.png",
                                           title=title, pred_label=pred_path.stem)))
            plots.append(str(plot_segment_errors(res.kitti, plot_dir / f"{name}_segments.png", title=title)))

    dicts = [r.to_dict() for r in results]
    mean = summarize(results) if len(results) > 1 else None
    payload: dict[str, Any] = dicts[0] if mean is None else {"pairs": dicts, "mean": mean}
    if plot_dir is not None:
        payload = {**payload, "plots": plots}
        with atomic_open(plot_dir / "evaluation.json", "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=2, allow_nan=False)
            fh.write("\n")

    if args.json:
        sys.stdout.write(json.dumps(payload, allow_nan=False) + "\n")
    else:
        text = format_text(dicts, mean)
        if plots:
            text += "\n\nplots: " + ", ".join(plots) + f"\nresults: {plot_dir / 'evaluation.json'}"
        sys.stdout.write(text + "\n")
    return 0
