"""Classical monocular visual odometry with OpenCV: KLT tracks and the essential matrix.

For each pair of consecutive frames (t, t+1):

1. Shi-Tomasi corners on frame t (``cv2.goodFeaturesToTrack``);
2. pyramidal Lucas-Kanade tracking into frame t+1 (``cv2.calcOpticalFlowPyrLK``),
   kept only when tracking back from t+1 lands within ``fb_threshold`` pixels
   of the start (forward-backward check);
3. the essential matrix by USAC-MAGSAC++ (or plain RANSAC) on the tracks
   (``cv2.findEssentialMat``), then ``cv2.recoverPose`` for the rotation and
   the unit-length translation direction (cheirality check);
4. the step length.

Monocular scale from ground truth: a single camera recovers translation only
up to scale, so the length of each step is taken from the ground truth,
``gt_scale[k] = ||t_gt(k -> k+1)||``, as is common practice for monocular
ORB-SLAM and VISO2-M numbers on KITTI. Without ground truth every step has
length 1 (the shape of the trajectory, not its size).

Conventions: ``recoverPose`` returns ``(R, t)`` that map a point from frame t's
camera coordinates to frame t+1's (``X_{t+1} = R X_t + t``); the relative
camera pose, the pose of frame t+1 seen from frame t as in
:func:`ramvo.geometry.relative_poses`, is its inverse ``[R^T | -R^T t]``.
Driving forward therefore gives a positive ``z``.

Failures: too few tracks, too little parallax (a still camera), no essential
matrix, or too few cheirality inliers (an almost pure rotation: the car turns
at walking speed, and the triangulated points lie behind or at infinity).
Every failure is counted in :attr:`ClassicalResult.failures`, and the pair
keeps the previous translation direction (constant velocity), at this step's
length. Its rotation is then fitted to the tracks as a pure rotation (the
closest rotation between the tracks' bearing vectors) when there are enough
tracks, which is exact for the degenerate cases above; with too few tracks the
previous rotation is kept as well.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Union

import cv2
import numpy as np

from ..data.kitti import read_sequence
from ..data.preprocess import to_gray
from ..errors import DataError
from ..geometry import integrate, relative_poses

logger = logging.getLogger(__name__)

__all__ = [
    "ClassicalSettings",
    "MotionEstimate",
    "ClassicalResult",
    "ClassicalVO",
    "intrinsics",
    "estimate_motion",
    "rotation_from_tracks",
    "gt_step_lengths",
    "classical_trajectory",
]

Frame = Union[str, os.PathLike, np.ndarray]
"""An image path, or a ``uint8`` image ``[H, W]`` (gray) or ``[H, W, 3]`` (BGR)."""

METHODS: dict[str, int] = {"ransac": cv2.RANSAC, "usac": cv2.USAC_MAGSAC}
"""Robust estimators accepted by :attr:`ClassicalSettings.method`."""


@dataclass(frozen=True)
class ClassicalSettings:
    """Parameters of :class:`ClassicalVO` (defaults suit KITTI at full resolution)."""

    max_corners: int = 2000
    """Shi-Tomasi corners detected per frame."""
    quality: float = 0.01
    """Minimum corner quality, relative to the best corner of the frame."""
    min_distance: float = 7.0
    """Minimum distance in pixels between two corners."""
    block_size: int = 7
    """Neighbourhood of the corner measure, in pixels."""
    lk_window: int = 15
    """Side of the Lucas-Kanade search window, in pixels."""
    lk_levels: int = 3
    """Pyramid levels of the tracker above the full image."""
    fb_threshold: float = 1.0
    """Largest forward-backward tracking error of a kept track, in pixels."""
    method: str = "usac"
    """Robust estimator of the essential matrix: "usac" (MAGSAC++, with local
    optimisation: rotation errors about half of plain RANSAC's on KITTI) or "ransac"."""
    prob: float = 0.999
    """Confidence of the robust estimator."""
    threshold: float = 1.0
    """Inlier threshold of the epipolar constraint, in pixels."""
    min_tracks: int = 20
    """Fewer good tracks than this is a failure."""
    min_inliers: int = 20
    """Fewer cheirality inliers in recoverPose than this is a failure."""
    min_parallax: float = 0.5
    """A median track displacement below this (pixels) is a failure (no baseline)."""
    scale: float = 1.0
    """Resize factor applied to every frame before tracking (the intrinsics follow)."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise DataError(f"classical VO method {self.method!r} is not one of "
                            f"{', '.join(METHODS)}")
        positive = {"max_corners": self.max_corners, "quality": self.quality,
                    "lk_window": self.lk_window, "threshold": self.threshold,
                    "fb_threshold": self.fb_threshold, "scale": self.scale,
                    "block_size": self.block_size}
        for key, value in positive.items():
            if not value > 0:
                raise DataError(f"classical VO setting {key}={value} must be > 0")
        if not 0 < self.prob < 1:
            raise DataError(f"classical VO setting prob={self.prob} must be in (0, 1)")
        if self.min_tracks < 5 or self.min_inliers < 5:
            raise DataError("classical VO needs min_tracks and min_inliers >= 5 "
                            "(the five-point algorithm)")


@dataclass
class MotionEstimate:
    """The motion between two frames found by :func:`estimate_motion`.

    ``R [3, 3]`` and unit ``t [3]`` are the relative camera pose (frame t+1
    seen from frame t), or None when the estimate failed, with ``reason``.
    """

    R: np.ndarray | None
    t: np.ndarray | None
    tracks: int
    inliers: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.R is not None


@dataclass
class ClassicalResult:
    """What :meth:`ClassicalVO.run` returns."""

    poses: np.ndarray
    """``[N, 4, 4]`` camera-to-world poses, the first the identity."""
    failures: int
    """Pairs without an essential-matrix pose (they kept the previous direction)."""
    reasons: dict[str, int] = field(default_factory=dict)
    """Failure count per reason ("tracks", "parallax", "essential", "inliers")."""
    tracks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """``[N-1]`` good tracks per pair."""
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """``[N-1]`` cheirality inliers per pair (0 on failure)."""
    seconds: float = 0.0
    """Wall time of the run, image decoding included."""

    @property
    def frames_per_second(self) -> float:
        return self.poses.shape[0] / self.seconds if self.seconds > 0 else float("inf")


def intrinsics(calib: np.ndarray) -> np.ndarray:
    """The camera matrix ``K [3, 3]`` of a projection matrix ``P0 [3, 4]`` (or of K itself)."""
    c = np.asarray(calib, dtype=np.float64)
    if c.shape not in ((3, 4), (3, 3)):
        raise DataError(f"calibration must be P0 [3, 4] or K [3, 3], got {list(c.shape)}")
    K = c[:, :3].copy()
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] != 0):
        raise DataError("calibration has no valid focal lengths (need fx, fy > 0)")
    return K / K[2, 2]


def _scaled_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of an image resized by (sx, sy), pixel centres kept aligned."""
    S = np.array([[sx, 0.0, 0.5 * (sx - 1)], [0.0, sy, 0.5 * (sy - 1)], [0.0, 0.0, 1.0]])
    return S @ K


def estimate_motion(p0: np.ndarray, p1: np.ndarray, K: np.ndarray,
                    settings: ClassicalSettings = ClassicalSettings()) -> MotionEstimate:
    """Relative camera pose from point matches ``p0, p1 [M, 2]`` (pixels in frames t, t+1).

    Returns the pose of frame t+1 in frame t's coordinates: rotation ``R``
    and unit translation ``t``, i.e. the inverse of ``recoverPose``'s
    point transform.
    """
    p0 = np.ascontiguousarray(p0, dtype=np.float64).reshape(-1, 2)
    p1 = np.ascontiguousarray(p1, dtype=np.float64).reshape(-1, 2)
    m = p0.shape[0]
    if m < settings.min_tracks:
        return MotionEstimate(None, None, m, 0, "tracks")
    if np.median(np.linalg.norm(p1 - p0, axis=1)) < settings.min_parallax:
        return MotionEstimate(None, None, m, 0, "parallax")
    E, mask = cv2.findEssentialMat(p0, p1, K, method=METHODS[settings.method],
                                   prob=settings.prob, threshold=settings.threshold)
    if E is None or E.ndim != 2 or E.shape[1] != 3 or E.shape[0] % 3 or E.shape[0] == 0:
        return MotionEstimate(None, None, m, 0, "essential")
    # the five-point solver may return several candidates: keep the one most points agree with
    candidates = [cv2.recoverPose(E[k:k + 3], p0, p1, K, mask=mask.copy())[:3]
                  for k in range(0, E.shape[0], 3)]
    n, R, t = max(candidates, key=lambda c: c[0])
    n = int(n)
    if n < settings.min_inliers:
        return MotionEstimate(None, None, m, n, "inliers")
    t = t.reshape(3)
    # recoverPose: X_{t+1} = R X_t + t; the camera pose of frame t+1 in frame t is the inverse
    return MotionEstimate(R.T, -R.T @ t / np.linalg.norm(t), m, n)


def _bearings(p: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Unit viewing rays ``[M, 3]`` of pixels ``p [M, 2]``."""
    rays = np.c_[p, np.ones(p.shape[0])] @ np.linalg.inv(K).T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def rotation_from_tracks(p0: np.ndarray, p1: np.ndarray, K: np.ndarray,
                         iterations: int = 3) -> np.ndarray:
    """Camera rotation ``[3, 3]`` (frame t+1 seen from frame t) of a purely rotating camera.

    Fits ``b1 = Q b0`` to the bearing vectors of the matches ``p0, p1 [M, 2]``
    (orthogonal Procrustes), refitting ``iterations - 1`` times to the tracks
    whose angular residual is within 3 times the median (independently moving
    objects drop out). As for :func:`estimate_motion`, the camera rotation is
    ``Q^T``.
    """
    b0 = _bearings(np.asarray(p0, dtype=np.float64).reshape(-1, 2), K)
    b1 = _bearings(np.asarray(p1, dtype=np.float64).reshape(-1, 2), K)
    keep = np.ones(b0.shape[0], dtype=bool)
    Q = np.eye(3)
    for _ in range(max(1, iterations)):
        U, _, Vt = np.linalg.svd(b1[keep].T @ b0[keep])
        Q = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        residual = np.linalg.norm(b1 - b0 @ Q.T, axis=1)
        inside = residual <= 3 * np.median(residual[keep])
        if inside.sum() < 3:
            break
        keep = inside
    return Q.T


def _gray(frame: Frame) -> np.ndarray:
    return to_gray(frame)


def _detect(img: np.ndarray, st: ClassicalSettings, mask: np.ndarray | None) -> np.ndarray | None:
    """Shi-Tomasi corners ``[M, 1, 2]`` of ``img`` (None: none), inside ``mask`` if given.

    With a mask, only the band of rows it covers (with a margin wider than the corner
    measure's neighbourhood) is searched: the same corners, without the cost of the rest.
    """
    if mask is None:
        return cv2.goodFeaturesToTrack(img, st.max_corners, st.quality, st.min_distance, blockSize=st.block_size)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    margin = st.block_size + 2
    top, bottom = max(0, int(rows[0]) - margin), min(img.shape[0], int(rows[-1]) + 1 + margin)
    corners = cv2.goodFeaturesToTrack(img[top:bottom], st.max_corners, st.quality, st.min_distance,
                                      mask=mask[top:bottom], blockSize=st.block_size)
    if corners is not None:
        corners[..., 1] += top
    return corners


class ClassicalVO:
    """Monocular VO on KLT tracks and the essential matrix (see the module docstring).

    Args:
        calib: ``P0 [3, 4]`` or ``K [3, 3]`` of the frames at their original size.
        settings: detector, tracker and estimator parameters.
    """

    def __init__(self, calib: np.ndarray, settings: ClassicalSettings = ClassicalSettings()) -> None:
        self.K = intrinsics(calib)
        self.settings = settings
        self._lk = dict(
            winSize=(settings.lk_window, settings.lk_window),
            maxLevel=settings.lk_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        )

    def _prepare(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """The gray image to track, resized by ``settings.scale``, and its K."""
        gray = _gray(frame)
        s = self.settings.scale
        if s == 1.0:
            return gray, self.K
        h, w = gray.shape
        size = (max(1, round(w * s)), max(1, round(h * s)))
        resized = cv2.resize(gray, size, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
        return resized, _scaled_intrinsics(self.K, size[0] / w, size[1] / h)

    def track(self, img0: np.ndarray, img1: np.ndarray, mask: np.ndarray | None = None,
              settings: ClassicalSettings | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Corners of ``img0`` and where they went in ``img1``: two ``[M, 2]`` float32 arrays.

        Only tracks that both trackers found and whose forward-backward error
        is within ``fb_threshold`` are kept. ``mask`` (``uint8 [H, W]``, nonzero where
        corners may lie) limits the detection to a region; ``settings`` replaces the
        tracker's own detection and forward-backward settings for this call.
        """
        st = settings if settings is not None else self.settings
        corners = _detect(img0, st, mask)
        if corners is None:
            empty = np.zeros((0, 2), dtype=np.float32)
            return empty, empty
        p0 = corners.reshape(-1, 1, 2).astype(np.float32)
        p1, ok1, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, None, **self._lk)
        back, ok2, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, None, **self._lk)
        fb = np.linalg.norm((back - p0).reshape(-1, 2), axis=1)
        keep = (ok1.reshape(-1) == 1) & (ok2.reshape(-1) == 1) & (fb < st.fb_threshold)
        h, w = img1.shape
        q = p1.reshape(-1, 2)
        keep &= (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
        return p0.reshape(-1, 2)[keep], q[keep]

    def run(self, frames: Iterable[Frame], gt_scale: np.ndarray | None = None) -> ClassicalResult:
        """Trajectory of a frame sequence, with counts and timing.

        Args:
            frames: N frames in time order (paths or uint8 images).
            gt_scale: ``[N-1]`` step lengths from the ground truth (monocular
                scale from ground truth, see the module docstring), e.g.
                :func:`gt_step_lengths`; None gives every step length 1.
        """
        start = time.perf_counter()
        scale = None if gt_scale is None else np.asarray(gt_scale, dtype=np.float64).reshape(-1)
        rels: list[np.ndarray] = []
        tracks: list[int] = []
        inliers: list[int] = []
        reasons: dict[str, int] = {}
        R_prev, t_prev = np.eye(3), np.array([0.0, 0.0, 1.0])
        prev: tuple[np.ndarray, np.ndarray] | None = None
        for frame in frames:
            img, K = self._prepare(frame)
            if prev is None:
                prev = (img, K)
                continue
            k = len(rels)
            if scale is not None and k >= scale.shape[0]:
                raise DataError(f"gt_scale holds {scale.shape[0]} step lengths but the sequence "
                                f"has more than {k + 1} frames; give one length per pair")
            if img.shape != prev[0].shape:
                raise DataError(f"frame {k + 1} is {img.shape[1]} x {img.shape[0]} but frame {k} "
                                f"is {prev[0].shape[1]} x {prev[0].shape[0]}; all frames of a "
                                "sequence must have one size")
            p0, p1 = self.track(prev[0], img)
            est = estimate_motion(p0, p1, K, self.settings)
            tracks.append(est.tracks)
            inliers.append(est.inliers)
            if est.ok:
                R_prev, t_prev = est.R, est.t
            else:
                reasons[est.reason] = reasons.get(est.reason, 0) + 1
                if est.tracks >= self.settings.min_tracks:
                    R_prev = rotation_from_tracks(p0, p1, K)
                logger.debug("pair %d: %s failure, keeping the previous direction", k, est.reason)
            rel = np.eye(4)
            rel[:3, :3] = R_prev
            rel[:3, 3] = t_prev * (1.0 if scale is None else scale[k])
            rels.append(rel)
            prev = (img, K)
        if prev is None:
            raise DataError("classical VO got no frames")
        if scale is not None and scale.shape[0] != len(rels):
            raise DataError(f"gt_scale holds {scale.shape[0]} step lengths for {len(rels)} pairs "
                            f"({len(rels) + 1} frames); give one length per pair")
        poses = integrate(np.array(rels).reshape(-1, 4, 4))
        return ClassicalResult(
            poses=poses,
            failures=sum(reasons.values()),
            reasons=reasons,
            tracks=np.array(tracks, dtype=np.int64),
            inliers=np.array(inliers, dtype=np.int64),
            seconds=time.perf_counter() - start,
        )

    def predict(self, frames: Iterable[Frame], gt_scale: np.ndarray | None = None) -> np.ndarray:
        """``[N, 4, 4]`` camera-to-world poses of N frames (see :meth:`run`)."""
        return self.run(frames, gt_scale).poses


def gt_step_lengths(poses: np.ndarray) -> np.ndarray:
    """``[N-1]`` lengths ``||t_gt(k -> k+1)||`` of the steps of a trajectory ``[N, 4, 4]``."""
    return np.linalg.norm(relative_poses(poses)[:, :3, 3], axis=1)


def classical_trajectory(root: str | Path, sequence: str, use_gt_scale: bool = True,
                         settings: ClassicalSettings = ClassicalSettings(),
                         max_frames: int | None = None) -> np.ndarray:
    """Classical VO poses ``[N, 4, 4]`` of a KITTI-layout sequence (``ROOT/sequences/XX``).

    With ``use_gt_scale`` the step lengths come from ``ROOT/poses/XX.txt``
    (monocular scale from ground truth); without it every step has length 1.
    ``max_frames`` keeps only the first frames.
    """
    seq = read_sequence(root, sequence)
    frames = seq.frames[:max_frames] if max_frames is not None else seq.frames
    scale = None
    if use_gt_scale:
        if seq.poses is None:
            raise DataError(f"sequence {sequence} has no ground truth ({seq.poses_path}) to take "
                            "the monocular scale from; pass use_gt_scale=False")
        scale = gt_step_lengths(seq.poses[:len(frames)])
    return ClassicalVO(seq.P0, settings).predict(frames, scale)
