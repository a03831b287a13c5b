"""Prediction engines compared on drives left out: RAM-VO alone, the epipolar engine, baselines.

For each fold of a leave-one-out harness (a checkpoint trained without drive XX), the
held-out drive XX is predicted by every engine with that fold's model, and evaluated
against its ground truth: the KITTI devkit's t_rel and r_rel, ATE, RPE, and how the
motion was read (:func:`motion_readout`): the scale error of the step lengths, the
ratio of read to true yaw per band of true yaw, and the ratio of read to true step length
where the car is slow. The rows are written as ``results.json`` and a markdown table
(:func:`format_engines`); nothing here chooses a checkpoint or a setting.
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..baselines.classical import ClassicalVO, gt_step_lengths
from ..baselines.constant import constant_motion, mean_step_length
from ..data.kitti import read_sequence
from ..epipolar import EpipolarOdometry, EpipolarSettings
from ..errors import ExperimentError
from ..geometry import pose_to_vector, relative_poses
from ..metrics import evaluate
from ..predict import Odometry
from ..sources import sequence_camera

__all__ = ["ENGINE_ROWS", "LEARNED_BASELINES", "DEFAULT_ENGINES", "YAW_BANDS_DEG", "MOVING_M", "step_ratios", "motion_readout", "engine_rows", "summarise_engines",
           "format_engines", "format_seeds"]

#: Bands of true yaw a frame (degrees) in which read/true yaw is reported.
YAW_BANDS_DEG = ((0.0, 0.1), (0.1, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, float("inf")))
#: A pair is "slow" when its true step is below this fraction of the drive's median step.
SLOW_FRACTION = 0.6
#: Step-length ratios are taken over the pairs whose true step is longer than this (metres).
MOVING_M = 0.05
#: The engines, in the table's order: name -> label.
ENGINE_ROWS = {
    "learned": "RAM-VO alone",
    "learned-planar": "RAM-VO alone, planar prior",
    "calibrated": "RAM-VO alone, calibrated on the other folds",
    "epipolar": "epipolar + RAM-VO scale (pair)",
    "epipolar-smooth": "epipolar + RAM-VO scale (smooth)",
    "epipolar-ground": "epipolar + ground-plane scale",
    "deepvo-small": "DeepVO-small alone",
    "classical-gt": "classical VO, ground-truth scale",
    "constant": "constant motion",
}
#: Engines that are models of their own, each needing its checkpoint of every fold (``baselines``).
LEARNED_BASELINES = ("deepvo-small",)
#: The engines :func:`engine_rows` runs by default: those that need no other checkpoint than the fold's.
DEFAULT_ENGINES = tuple(e for e in ENGINE_ROWS if e != "calibrated" and e not in LEARNED_BASELINES)


def step_ratios(steps: Sequence[float | None], truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``found [N]``: the pairs with a predicted step (``None``: none, e.g. no road plane); and
    predicted over true step in the pairs found that move over :data:`MOVING_M`."""
    found = np.array([s is not None for s in steps])
    moving = found & (truth > MOVING_M)
    pred = np.array([np.nan if s is None else s for s in steps], dtype=np.float64)
    return found, pred[moving] / truth[moving]


def motion_readout(gt: np.ndarray, pred: np.ndarray) -> dict[str, float | None]:
    """How ``pred [N, 4, 4]`` read the motion of ``gt [N, 4, 4]``, pair by pair.

    ``scale_err``: median of ``|step_pred / step_true - 1|`` (pairs that move over :data:`MOVING_M`);
    ``scale_iqr``: the interquartile range of ``step_pred / step_true``; ``yaw_<a>-<b>``: in
    the pairs whose true yaw is in ``[a, b)`` degrees, the mean read yaw in the true yaw's
    direction over the mean true yaw (1: read at its true size); ``slow_ratio``: mean read
    over mean true step in the pairs slower than 0.6 of the drive's median step.
    """
    rel_gt, rel_pred = relative_poses(gt), relative_poses(pred)
    n = min(len(rel_gt), len(rel_pred))
    rel_gt, rel_pred = rel_gt[:n], rel_pred[:n]
    step_gt = np.linalg.norm(rel_gt[:, :3, 3], axis=1)
    step_pred = np.linalg.norm(rel_pred[:, :3, 3], axis=1)
    out: dict[str, float | None] = {}
    moving = step_gt > MOVING_M
    ratio = step_pred[moving] / step_gt[moving]
    out["scale_err"] = float(np.median(np.abs(ratio - 1.0))) if ratio.size else None
    out["scale_iqr"] = float(np.subtract(*np.percentile(ratio, [75, 25]))) if ratio.size else None
    yaw_gt = np.degrees(pose_to_vector(rel_gt)[:, 2])
    yaw_pred = np.degrees(pose_to_vector(rel_pred)[:, 2])
    for lo, hi in YAW_BANDS_DEG:
        band = (np.abs(yaw_gt) >= lo) & (np.abs(yaw_gt) < hi)
        key = f"yaw_{lo:g}-{hi:g}" if np.isfinite(hi) else f"yaw_>{lo:g}"
        true = np.abs(yaw_gt[band]).mean() if band.any() else 0.0
        out[key] = float((yaw_pred[band] * np.sign(yaw_gt[band])).mean() / true) if band.any() and true > 0 else None
    slow = moving & (step_gt < SLOW_FRACTION * np.median(step_gt[moving])) if moving.any() else moving
    out["slow_pairs"] = float(slow.sum())
    out["slow_ratio"] = float(step_pred[slow].mean() / step_gt[slow].mean()) if slow.any() else None
    return out


def _figures(gt: np.ndarray, pred: np.ndarray) -> dict[str, float | None]:
    res = evaluate(gt, pred, align="se3", truncate=True)
    k = res.kitti
    return {"t_rel": k.t_rel, "r_rel": k.r_rel,
            "ate": res.ate.rmse, "rpe_trans": res.rpe.trans_rmse, "rpe_rot": res.rpe.rot_rmse,
            **motion_readout(gt, pred)}


def engine_rows(folds: Mapping[str, str | Path], data: str | Path, train_drives: Mapping[str, Sequence[str]],
                engines: Sequence[str] = DEFAULT_ENGINES,
                max_frames: int | None = None,
                calibrated: Mapping[str, str | Path] | None = None,
                baselines: Mapping[str, Mapping[str, str | Path]] | None = None) -> list[dict[str, Any]]:
    """One row a (held-out drive, engine): ``folds`` maps drive XX to the checkpoint trained
    without it, ``train_drives`` XX to the drives that checkpoint trained on (the constant
    motion's mean step), ``calibrated`` XX to that checkpoint calibrated on the other folds
    (engine ``calibrated``: :func:`ramvo.experiment.loo.calibrate_folds`), ``baselines`` a
    learned baseline's engine (``deepvo-small``) to its checkpoint trained without XX, for each
    XX; every drive is read from the KITTI-layout ``data``."""
    unknown = [e for e in engines if e not in ENGINE_ROWS]
    if unknown:
        raise ExperimentError(f"unknown engine {unknown[0]!r}; choose from {', '.join(ENGINE_ROWS)}")
    if "calibrated" in engines and (calibrated is None or set(calibrated) != set(folds)):
        raise ExperimentError("engine 'calibrated' needs each fold's calibrated checkpoint")
    baselines = baselines or {}
    for name in (e for e in engines if e in LEARNED_BASELINES):
        if name not in baselines or set(baselines[name]) != set(folds):
            raise ExperimentError(f"engine {name!r} needs its checkpoint of each fold (trained without the drive)")
    rows: list[dict[str, Any]] = []
    for drive, ckpt in folds.items():
        seq = read_sequence(data, drive)
        if seq.poses is None:
            raise ExperimentError(f"drive {drive} has no ground truth in {data}/poses")
        frames = seq.frames[:max_frames]
        gt = seq.poses[: len(frames)]
        camera = sequence_camera(seq)
        vo = Odometry.from_checkpoint(ckpt, camera=camera)
        for engine in engines:
            vo.prior = "planar" if engine == "learned-planar" else "none"  # every other engine: RAM-VO as trained
            if engine in ("learned", "learned-planar"):
                poses = vo.predict(frames).poses
            elif engine == "calibrated":
                poses = Odometry.from_checkpoint(calibrated[drive], camera=camera).predict(frames).poses  # type: ignore[index]
            elif engine in baselines:
                poses = Odometry.from_checkpoint(baselines[engine][drive], camera=camera).predict(frames).poses
            elif engine.startswith("epipolar"):
                scale = {"epipolar-smooth": "smooth", "epipolar-ground": "ground"}.get(engine, "pair")
                pred = EpipolarOdometry(vo, camera, EpipolarSettings(scale=scale)).predict(frames)
                poses = pred.poses
            elif engine == "classical-gt":
                poses = ClassicalVO(seq.P0).predict(frames, gt_step_lengths(gt))
            else:
                train = [read_sequence(data, d).poses for d in train_drives[drive]]
                poses = constant_motion(len(frames), mean_step_length([p for p in train if p is not None]))
            used = (calibrated[drive] if engine == "calibrated"  # type: ignore[index]
                    else baselines[engine][drive] if engine in baselines else ckpt)
            rows.append({"drive": drive, "engine": engine, "label": ENGINE_ROWS[engine], "frames": len(frames),
                         "checkpoint": str(used), **_figures(gt, poses)})
    return rows


FIGURES = (("t_rel", "t_rel %", 1), ("r_rel", "r_rel deg/100m", 2), ("ate", "ATE m", 2),
           ("rpe_trans", "RPE m", 3), ("rpe_rot", "RPE deg", 3), ("scale_err", "scale err", 3), ("scale_iqr", "scale IQR", 3),
           ("yaw_0-0.1", "yaw <0.1", 2), ("yaw_0.1-0.25", "yaw 0.1-0.25", 2), ("yaw_0.25-0.5", "yaw 0.25-0.5", 2),
           ("yaw_0.5-1", "yaw 0.5-1", 2), ("yaw_>1", "yaw >1", 2), ("slow_ratio", "slow", 2))


def summarise_engines(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per engine, the mean of each figure over the drives that have it (``n_<key>``: how many)."""
    out = []
    for engine in dict.fromkeys(r["engine"] for r in rows):
        mine = [r for r in rows if r["engine"] == engine]
        entry: dict[str, Any] = {"engine": engine, "label": mine[0]["label"], "drives": len(mine)}
        for key, _, _ in FIGURES:
            values = [r[key] for r in mine if r.get(key) is not None]
            entry[key] = statistics.fmean(values) if values else None
            entry[f"n_{key}"] = len(values)
        out.append(entry)
    return out


def _cell(v: Any, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def format_engines(rows: Sequence[Mapping[str, Any]]) -> str:
    """The markdown of :func:`engine_rows`: each drive's rows, then the means over drives."""
    head = "| drive | engine | " + " | ".join(h for _, h, _ in FIGURES) + " |"
    rule = "|---|---|" + "---:|" * len(FIGURES)
    lines = [head, rule]
    for r in rows:
        lines.append(f"| {r['drive']} | {r['label']} | " + " | ".join(_cell(r.get(k), d) for k, _, d in FIGURES) + " |")
    lines += ["", "Means over the held-out drives (t_rel and r_rel over the drives of 100 m or more):", "",
              "| engine | " + " | ".join(h for _, h, _ in FIGURES) + " |", "|---|" + "---:|" * len(FIGURES)]
    for e in summarise_engines(rows):
        lines.append(f"| {e['label']} | " + " | ".join(_cell(e.get(k), d) for k, _, d in FIGURES) + " |")
    lines += ["", "scale err: median |predicted / true step - 1|; scale IQR: the interquartile range of "
              "predicted / true step; yaw A-B: read / true yaw in the pairs whose "
              "true yaw is A-B deg a frame; slow: read / true step where the car moves under "
              f"{SLOW_FRACTION:g} of the drive's median step."]
    return "\n".join(lines) + "\n"


def format_seeds(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """The markdown of several seeds' :func:`engine_rows` (``runs``: a name, e.g. the recipe and
    seed, -> its rows): each seed's means over its drives, then per engine the mean over the
    seeds ± their standard deviation, and the paired difference of each engine from the first
    (the same folds: the seeds' mean difference ± its standard deviation)."""
    head = " | ".join(h for _, h, _ in FIGURES)
    lines = [f"| seed | engine | {head} |", "|---|---|" + "---:|" * len(FIGURES)]
    means: dict[str, list[dict[str, Any]]] = {}
    for name, rows in runs.items():
        for e in summarise_engines(rows):
            means.setdefault(e["engine"], []).append(e)
            lines.append(f"| {name} | {e['label']} | " + " | ".join(_cell(e.get(k), d) for k, _, d in FIGURES) + " |")
    engines = list(means)
    lines += ["", f"Over {len(runs)} seeds (mean ± std of the seeds' means; Δ: the paired difference from "
              f"{means[engines[0]][0]['label']}, mean ± std over the seeds):", "",
              f"| engine | {head} |", "|---|" + "---:|" * len(FIGURES)]

    def spread(values: list[float], digits: int, signed: bool = False) -> str:
        if not values:
            return "-"
        m = statistics.fmean(values)
        sd = f" ± {statistics.stdev(values):.{digits}f}" if len(values) > 1 else ""
        return f"{m:+.{digits}f}{sd}" if signed else f"{m:.{digits}f}{sd}"

    for engine in engines:
        label = means[engine][0]["label"]
        lines.append(f"| {label} | " + " | ".join(
            spread([e[k] for e in means[engine] if e.get(k) is not None], d) for k, _, d in FIGURES) + " |")
        if engine != engines[0] and len(means[engine]) == len(means[engines[0]]):
            lines.append(f"| Δ {label} | " + " | ".join(spread(
                [e[k] - b[k] for e, b in zip(means[engine], means[engines[0]])
                 if e.get(k) is not None and b.get(k) is not None], d, signed=True) for k, _, d in FIGURES) + " |")
    return "\n".join(lines) + "\n"

