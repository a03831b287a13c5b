"""Trajectory metrics: KITTI t_rel / r_rel, ATE and RPE.

* :func:`kitti_odometry_error` follows the KITTI odometry devkit
  (``evaluate_odometry.cpp``): no alignment; segments of 100..800 m measured
  along the ground truth, starting every 10th frame; for each segment the
  error pose ``inv(inv(P_a) P_b) @ (inv(G_a) G_b)``; rotation error
  ``acos(clip(0.5 (tr - 1), -1, 1)) / length`` and translation error
  ``|t| / length``. ``t_rel`` is the mean over all segments in percent,
  ``r_rel`` in degrees per 100 m. The devkit works in single precision; this
  module works in double precision.
* :func:`ate`: absolute trajectory error of the positions after an optional
  Umeyama alignment (SE(3) or Sim(3)) of the prediction onto the ground truth.
* :func:`rpe`: relative pose error between frames ``i`` and ``i + delta``,
  without alignment: the translation norm and rotation angle of
  ``inv(inv(G_i) G_j) @ (inv(P_i) P_j)``.

Units: t_rel in %, r_rel in deg/100 m, ATE and RPE translation in metres,
RPE rotation in degrees.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import MetricsError
from .geometry import relative
from .tables import finite

logger = logging.getLogger(__name__)

__all__ = [
    "KITTI_LENGTHS",
    "ALIGNMENTS",
    "LengthError",
    "KittiOdometryResult",
    "AteResult",
    "RpeResult",
    "EvaluationResult",
    "trajectory_distances",
    "kitti_odometry_error",
    "umeyama",
    "ate",
    "rpe",
    "evaluate",
    "summarize",
    "sigma_coverage",
    "GAUSSIAN_COVERAGE",
]

KITTI_LENGTHS: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
ALIGNMENTS: tuple[str, ...] = ("se3", "sim3", "none")
UNITS: dict[str, str] = {
    "t_rel": "%",
    "r_rel": "deg/100m",
    "ate": "m",
    "rpe_trans": "m",
    "rpe_rot": "deg",
}


def _poses(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (4, 4):
        raise MetricsError(f"{name} must have shape [N, 4, 4], got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise MetricsError(f"{name} contains NaN or inf")
    return a


def _same_length(gt: np.ndarray, pred: np.ndarray) -> None:
    if gt.shape[0] != pred.shape[0]:
        raise MetricsError(
            f"ground truth has {gt.shape[0]} poses but prediction has {pred.shape[0]}; "
            "use --truncate (truncate=True) to compare pose k with pose k over the shorter length"
        )


# ---------------------------------------------------------------- KITTI devkit


@dataclass
class LengthError:
    """Mean errors of the segments of one length.

    ``t_rel`` in %, ``r_rel`` in deg/100 m; None when there is no segment.
    """

    length: float
    n_segments: int
    t_rel: float | None
    r_rel: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"length": self.length, "n_segments": self.n_segments, "t_rel": self.t_rel, "r_rel": self.r_rel}


@dataclass
class KittiOdometryResult:
    """KITTI devkit errors of one trajectory.

    Attributes:
        t_rel: mean translation error over all segments, % (None without segment).
        r_rel: mean rotation error over all segments, deg/100 m (None without segment).
        n_segments: number of segments.
        per_length: one :class:`LengthError` per requested length.
        gt_length: length of the ground-truth path, m.
        reason: why t_rel/r_rel are None, else None.
        first_frame, segment_length, t_err, r_err: per segment ``[S]``; ``t_err``
            in m/m and ``r_err`` in rad/m as in the devkit.
    """

    t_rel: float | None
    r_rel: float | None
    n_segments: int
    per_length: list[LengthError]
    gt_length: float
    reason: str | None = None
    first_frame: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)
    segment_length: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    t_err: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    r_err: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)


def trajectory_distances(poses: np.ndarray) -> np.ndarray:
    """Cumulative path length at each pose: ``[N, 4, 4] -> [N]`` (starts at 0)."""
    p = _poses(poses, "poses")
    steps = np.linalg.norm(np.diff(p[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _devkit_rotation_error(E: np.ndarray) -> np.ndarray:
    """Angle of error poses ``[S, 4, 4] -> [S]`` rad, the devkit's trace formula."""
    d = 0.5 * (np.trace(E[:, :3, :3], axis1=1, axis2=2) - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def kitti_odometry_error(
    gt: np.ndarray,
    pred: np.ndarray,
    lengths: Sequence[float] = KITTI_LENGTHS,
    step: int = 10,
) -> KittiOdometryResult:
    """KITTI devkit translation and rotation errors, poses ``[N, 4, 4]`` each.

    A trajectory too short for any segment gives ``t_rel = r_rel = None``,
    ``n_segments = 0`` and a ``reason``.
    """
    gt = _poses(gt, "ground truth")
    pred = _poses(pred, "prediction")
    _same_length(gt, pred)
    if step < 1:
        raise MetricsError(f"step must be >= 1 frame, got {step}")
    lengths = [float(x) for x in lengths]
    if not lengths or any(not (x > 0) for x in lengths):
        raise MetricsError(f"segment lengths must be positive metres, got {lengths}")

    dist = trajectory_distances(gt)
    n = gt.shape[0]
    firsts: list[np.ndarray] = []
    lasts: list[np.ndarray] = []
    lens: list[np.ndarray] = []
    starts = np.arange(0, n, step)
    for length in lengths:
        # first frame whose distance exceeds dist[first] + length
        last = np.searchsorted(dist, dist[starts] + length, side="right")
        ok = last < n
        firsts.append(starts[ok])
        lasts.append(last[ok])
        lens.append(np.full(int(ok.sum()), length))
    # devkit order: for each first frame, for each length
    first = np.concatenate(firsts)
    last_f = np.concatenate(lasts)
    seg_len = np.concatenate(lens)
    order = np.lexsort((np.concatenate([np.full(len(f), i) for i, f in enumerate(firsts)]), first))
    first, last_f, seg_len = first[order], last_f[order], seg_len[order]

    # The devkit inverts with a general matrix inverse.
    delta_gt = np.linalg.inv(gt[first]) @ gt[last_f]
    delta_pred = np.linalg.inv(pred[first]) @ pred[last_f]
    err = np.linalg.inv(delta_pred) @ delta_gt
    r_err = _devkit_rotation_error(err) / seg_len
    t_err = np.linalg.norm(err[:, :3, 3], axis=1) / seg_len

    per_length = []
    for length in lengths:
        m = seg_len == length
        k = int(m.sum())
        per_length.append(
            LengthError(
                length=length,
                n_segments=k,
                t_rel=float(t_err[m].mean() * 100.0) if k else None,
                r_rel=float(np.degrees(r_err[m].mean()) * 100.0) if k else None,
            )
        )
    total = float(dist[-1])
    if first.size == 0:
        reason = (
            f"no {min(lengths):g} m segment: trajectory is only {total:.1f} m long; "
            "t_rel/r_rel undefined, see ATE and RPE"
        )
        logger.debug(reason)
        return KittiOdometryResult(None, None, 0, per_length, total, reason)
    return KittiOdometryResult(
        t_rel=float(t_err.mean() * 100.0),
        r_rel=float(np.degrees(r_err.mean()) * 100.0),
        n_segments=int(first.size),
        per_length=per_length,
        gt_length=total,
        reason=None,
        first_frame=first,
        segment_length=seg_len,
        t_err=t_err,
        r_err=r_err,
    )


# ---------------------------------------------------------------- ATE


def umeyama(x: np.ndarray, y: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares ``(R [3,3], t [3], s)`` with ``y ~ s R x + t`` for points ``[N, 3]``.

    Umeyama (1991). Collinear or planar point sets are accepted (the aligned
    points are then still unique); with ``with_scale``, a prediction or a ground
    truth that does not move raises :class:`MetricsError` (no scale to fit, or
    the scale 0 that collapses the prediction).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2:
        raise MetricsError(f"point sets must have the same shape [N, D], got {list(x.shape)} and {list(y.shape)}")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float((xc**2).sum(axis=1).mean())
    cov = yc.T @ xc / x.shape[0]
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(x.shape[1])
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[-1, -1] = -1.0
    R = U @ S @ Vt
    if with_scale:
        if var_x <= 1e-12:
            raise MetricsError("the prediction does not move, so no Sim(3) scale can be fitted; use --align se3 or none")
        if float((yc**2).sum(axis=1).mean()) <= 1e-12:
            raise MetricsError("the ground truth does not move, so a Sim(3) alignment would shrink the "
                               "prediction to a point (scale 0, ATE 0); use --align se3 or none")
        s = float(np.trace(np.diag(D) @ S) / var_x)
    else:
        s = 1.0
    t = my - s * R @ mx
    return R, t, s


@dataclass
class AteResult:
    """Absolute trajectory error of positions, metres; ``scale`` of the alignment."""

    rmse: float
    mean: float
    median: float
    std: float
    max: float
    scale: float
    n: int
    align: str

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("rmse", "mean", "median", "std", "max", "scale", "n", "align")}


def ate(gt: np.ndarray, pred: np.ndarray, align: str = "se3") -> AteResult:
    """ATE of poses ``[N, 4, 4]`` after aligning ``pred`` onto ``gt`` ("se3", "sim3" or "none")."""
    gt = _poses(gt, "ground truth")
    pred = _poses(pred, "prediction")
    _same_length(gt, pred)
    if align not in ALIGNMENTS:
        raise MetricsError(f"unknown alignment {align!r}; use one of {', '.join(ALIGNMENTS)}")
    if gt.shape[0] == 0:
        raise MetricsError("no poses to compare")
    g = gt[:, :3, 3]
    p = pred[:, :3, 3]
    scale = 1.0
    if align != "none":
        R, t, scale = umeyama(p, g, with_scale=align == "sim3")
        p = scale * p @ R.T + t
    e = np.linalg.norm(g - p, axis=1)
    return AteResult(
        rmse=float(np.sqrt(np.mean(e**2))),
        mean=float(e.mean()),
        median=float(np.median(e)),
        std=float(e.std()),
        max=float(e.max()),
        scale=float(scale),
        n=int(e.size),
        align=align,
    )


# ---------------------------------------------------------------- RPE


@dataclass
class RpeResult:
    """Relative pose error: translation in m, rotation in degrees."""

    trans_rmse: float
    rot_rmse: float
    trans_mean: float
    rot_mean: float
    n: int
    delta: int

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("trans_rmse", "rot_rmse", "trans_mean", "rot_mean", "n", "delta")}


def rpe(gt: np.ndarray, pred: np.ndarray, delta: int = 1) -> RpeResult:
    """RPE between frames ``i`` and ``i + delta`` of poses ``[N, 4, 4]``, no alignment."""
    gt = _poses(gt, "ground truth")
    pred = _poses(pred, "prediction")
    _same_length(gt, pred)
    if delta < 1:
        raise MetricsError(f"delta must be >= 1 frame, got {delta}")
    if gt.shape[0] <= delta:
        raise MetricsError(f"RPE with delta {delta} needs more than {delta} poses, got {gt.shape[0]}")
    rel_gt = relative(gt[:-delta], gt[delta:])
    rel_pred = relative(pred[:-delta], pred[delta:])
    E = relative(rel_gt, rel_pred)
    te = np.linalg.norm(E[:, :3, 3], axis=1)
    re = np.degrees(Rotation.from_matrix(E[:, :3, :3]).magnitude())
    return RpeResult(
        trans_rmse=float(np.sqrt(np.mean(te**2))),
        rot_rmse=float(np.sqrt(np.mean(re**2))),
        trans_mean=float(te.mean()),
        rot_mean=float(re.mean()),
        n=int(te.size),
        delta=int(delta),
    )


# ---------------------------------------------------------------- all together


@dataclass
class EvaluationResult:
    """All metrics of one (ground truth, prediction) pair."""

    kitti: KittiOdometryResult
    ate: AteResult
    rpe: RpeResult
    align: str
    n_poses: int
    n_gt: int
    n_pred: int
    truncated: bool
    gt_name: str = ""
    pred_name: str = ""

    @property
    def note(self) -> str | None:
        """Why t_rel/r_rel are undefined, or None."""
        return self.kitti.reason

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (no NaN: undefined values are None)."""
        d: dict[str, Any] = {
            "gt": self.gt_name,
            "pred": self.pred_name,
            "t_rel": finite(self.kitti.t_rel),
            "r_rel": finite(self.kitti.r_rel),
            "ate": self.ate.rmse,
            "rpe_trans": self.rpe.trans_rmse,
            "rpe_rot": self.rpe.rot_rmse,
            "align": self.align,
            "scale": self.ate.scale,
            "n_poses": self.n_poses,
            "n_gt": self.n_gt,
            "n_pred": self.n_pred,
            "truncated": self.truncated,
            "gt_length_m": self.kitti.gt_length,
            "n_segments": self.kitti.n_segments,
            "per_length": [p.to_dict() for p in self.kitti.per_length],
            "ate_stats": self.ate.to_dict(),
            "rpe_stats": self.rpe.to_dict(),
            "units": dict(UNITS),
        }
        if self.note:
            d["note"] = self.note
        return d


def evaluate(
    gt: np.ndarray,
    pred: np.ndarray,
    align: str = "se3",
    truncate: bool = False,
    gt_name: str = "",
    pred_name: str = "",
) -> EvaluationResult:
    """KITTI t_rel/r_rel, ATE and RPE of ``pred`` against ``gt`` (poses ``[N, 4, 4]``).

    Pose ``k`` of one is compared with pose ``k`` of the other. Different
    lengths raise :class:`MetricsError` unless ``truncate``, which cuts both to
    the shorter one.
    """
    gt = _poses(gt, f"ground truth {gt_name}".strip())
    pred = _poses(pred, f"prediction {pred_name}".strip())
    if align not in ALIGNMENTS:
        raise MetricsError(f"unknown alignment {align!r}; use one of {', '.join(ALIGNMENTS)}")
    n_gt, n_pred = gt.shape[0], pred.shape[0]
    if n_gt != n_pred:
        if not truncate:
            g = f" ({gt_name})" if gt_name else ""
            p = f" ({pred_name})" if pred_name else ""
            raise MetricsError(
                f"ground truth{g} has {n_gt} poses but prediction{p} has {n_pred}; "
                "pass --truncate to compare pose k with pose k over the first "
                f"{min(n_gt, n_pred)} poses"
            )
        n = min(n_gt, n_pred)
        logger.debug("truncating to %d poses (gt %d, pred %d)", n, n_gt, n_pred)
        gt, pred = gt[:n], pred[:n]
    if gt.shape[0] < 2:
        names = " and ".join(n for n in (gt_name, pred_name) if n)
        raise MetricsError(f"need at least 2 poses to evaluate{f' ({names})' if names else ''}, "
                           f"got {gt.shape[0]}")
    return EvaluationResult(
        kitti=kitti_odometry_error(gt, pred),
        ate=ate(gt, pred, align=align),
        rpe=rpe(gt, pred, delta=1),
        align=align,
        n_poses=int(gt.shape[0]),
        n_gt=int(n_gt),
        n_pred=int(n_pred),
        truncated=bool(n_gt != n_pred),
        gt_name=gt_name,
        pred_name=pred_name,
    )


def summarize(results: Sequence[EvaluationResult]) -> dict[str, Any]:
    """Mean of each headline metric over pairs (pairs where it is undefined are skipped)."""
    out: dict[str, Any] = {"n_pairs": len(results)}
    for key in ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot"):
        vals = [r.to_dict()[key] for r in results]
        vals = [v for v in vals if v is not None]
        out[key] = float(np.mean(vals)) if vals else None
        if key == "t_rel":
            out["n_pairs_with_segments"] = len(vals)
    return out


GAUSSIAN_COVERAGE: dict[int, float] = {k: 100.0 * math.erf(k / math.sqrt(2.0)) for k in (1, 2)}
"""Percent of a Gaussian's samples within 1 and 2 standard deviations of its mean."""


def sigma_coverage(pred: np.ndarray, sigma: np.ndarray, target: np.ndarray, k: float = 1.0) -> float:
    """Percent of the pose components whose error is within ``k`` predicted standard deviations.

    ``pred``, ``sigma``, ``target`` ``[M, 6]`` (relative pose vectors of M
    frame pairs and the predicted std of each component, in the same units).
    A calibrated Gaussian uncertainty gives :data:`GAUSSIAN_COVERAGE` (68.3 %
    at k = 1, 95.4 % at k = 2); less means over-confident, more under-confident.
    """
    pred, sigma, target = (np.asarray(a, dtype=np.float64) for a in (pred, sigma, target))
    if not (pred.shape == sigma.shape == target.shape) or pred.ndim != 2 or pred.shape[0] == 0:
        raise ValueError(f"pred, sigma and target must be the same [M, 6] shape, got "
                         f"{pred.shape}, {sigma.shape}, {target.shape}")
    if np.any(~np.isfinite(sigma)) or np.any(sigma <= 0):
        raise ValueError("sigma must be finite and positive")
    return float(100.0 * np.mean(np.abs(pred - target) <= k * sigma))
