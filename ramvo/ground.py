"""Metric scale from one camera: the road plane seen at the camera's known height.

The essential matrix of a pair of frames gives the rotation and the translation direction,
with the step length unknown. Triangulated with a unit step, every tracked point of the road
lies on a plane whose distance from the camera, ``h``, is in units of that step; the camera
stands ``H`` metres above the road (KITTI's and the synthetic world's camera: 1.65 m), so the
step was ``H / h`` metres. Per pair of consecutive frames:

1. corners in the road region in front of the car (a trapezoid below the horizon, widening to
   the bottom corners of the frame; its top is ``horizon_deg`` below the optical axis),
   detected with a low quality threshold (asphalt has weak texture) and tracked by KLT with a
   forward-backward check;
2. triangulated with the pair's rotation and unit direction (the camera of frame t at the
   origin), the points in front of both cameras kept;
3. a plane by RANSAC among planes within ``max_tilt_deg`` of level (the camera's y axis points
   down to the road), inliers within ``inlier_fraction`` of its distance; refitted to its
   inliers by least squares.

The pair has no ground scale (:attr:`GroundEstimate.reason`) when the geometry failed, when too
few road points were tracked or triangulated (``points``), or when no level plane has enough
inliers (``plane``): a car ahead covering the road, a crest, a frame without a road.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .baselines.classical import ClassicalSettings, ClassicalVO, MotionEstimate
from .errors import PredictError

__all__ = ["GroundSettings", "GroundEstimate", "GroundScale", "road_region", "plane_height", "CAMERA_HEIGHT"]

#: Height of KITTI's cameras above the road, metres (the synthetic world's camera too).
CAMERA_HEIGHT = 1.65

#: Corners of the road region: many, weak and close together (asphalt has little texture).
ROAD_TRACKING = ClassicalSettings(max_corners=600, quality=0.001, min_distance=5.0, fb_threshold=0.5)


@dataclass(frozen=True)
class GroundSettings:
    """Parameters of :class:`GroundScale` (defaults suit KITTI's camera)."""

    camera_height: float = CAMERA_HEIGHT
    """Height of the camera's centre above the road, metres."""
    tracking: ClassicalSettings = ROAD_TRACKING
    """Corner detection and tracking in the road region."""
    horizon_deg: float = 2.0
    """The road region starts this far below the optical axis (degrees)."""
    top_half_width_deg: float = 6.4
    """Half the width of the road region's top edge, seen from the camera (degrees)."""
    max_tilt_deg: float = 10.0
    """A road plane's normal is within this of the camera's down axis (degrees)."""
    inlier_fraction: float = 0.1
    """A point is on the plane when within this fraction of the plane's distance of it."""
    iterations: int = 200
    """RANSAC draws of 3 points."""
    min_points: int = 20
    """Fewer triangulated road points, or plane inliers, than this: no ground scale."""
    seed: int = 0
    """Seed of the RANSAC draws (the same frames give the same scale)."""

    def __post_init__(self) -> None:
        if not self.camera_height > 0:
            raise PredictError(f"camera height must be > 0 metres, got {self.camera_height}")
        if not 0 < self.inlier_fraction < 1:
            raise PredictError(f"inlier_fraction must be in (0, 1), got {self.inlier_fraction}")
        if self.iterations < 1 or self.min_points < 3:
            raise PredictError("the ground plane needs iterations >= 1 and min_points >= 3")
        if not 0 < self.max_tilt_deg < 90:
            raise PredictError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg}")


@dataclass(frozen=True)
class GroundEstimate:
    """The road plane of one pair: its distance in units of the step (None: no plane, see
    ``reason``), the triangulated road points and the plane's inliers."""

    height: float | None
    points: int
    inliers: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.height is not None


def road_region(K: np.ndarray, size: tuple[int, int], settings: GroundSettings = GroundSettings()) -> np.ndarray:
    """The ``uint8 [H, W]`` mask (255 inside) of the road region of frames of ``size = (W, H)``."""
    w, h = size
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    top = cy + fy * np.tan(np.radians(settings.horizon_deg))
    half = fx * np.tan(np.radians(settings.top_half_width_deg))
    mask = np.zeros((h, w), dtype=np.uint8)
    if top < h - 1:
        corners = np.array([[cx - half, top], [cx + half, top], [w - 1, h - 1], [0, h - 1]])
        cv2.fillConvexPoly(mask, np.round(corners).astype(np.int32), 255)
    return mask


def _triangulate(p0: np.ndarray, p1: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points ``[M, 3]`` in frame t's camera of matches ``p0, p1 [M, 2]``, frame t+1 at pose
    ``(R, t)`` in frame t (unit step); only those in front of both cameras."""
    P0 = K @ np.c_[np.eye(3), np.zeros(3)]
    P1 = K @ np.c_[R.T, -R.T @ t]
    X = cv2.triangulatePoints(P0, P1, p0.T.astype(np.float64), p1.T.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        X = (X[:3] / X[3]).T
    ok = np.isfinite(X).all(axis=1)
    X = X[ok]
    X1 = (X - t) @ R  # in frame t+1's camera: R^T (X - t)
    return X[(X[:, 2] > 0) & (X1[:, 2] > 0)]


def plane_height(points: np.ndarray, settings: GroundSettings = GroundSettings(),
                 rng: np.random.Generator | None = None) -> tuple[float | None, int]:
    """The distance from the camera of the level plane most ``points [M, 3]`` lie on, and its
    inlier count (None, 0 without one); see the module docstring."""
    m = len(points)
    if m < settings.min_points:
        return None, 0
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    idx = np.argpartition(rng.random((settings.iterations, m)), 2, axis=1)[:, :3]  # 3 distinct points a draw
    s = points[idx]  # [I, 3, 3]
    n = np.cross(s[:, 1] - s[:, 0], s[:, 2] - s[:, 0])
    norm = np.linalg.norm(n, axis=1)
    good = norm > 0
    n[good] /= norm[good, None]
    n *= np.where(n[:, 1:2] < 0, -1.0, 1.0)
    d = np.einsum("ij,ij->i", n, s[:, 0])
    cos_tilt = np.cos(np.radians(settings.max_tilt_deg))
    good &= (n[:, 1] >= cos_tilt) & (d > 0)
    if not good.any():
        return None, 0
    n, d = n[good], d[good]
    inside = np.abs(points @ n.T - d) < settings.inlier_fraction * d  # [M, I']
    best = int(np.argmax(inside.sum(axis=0)))
    inl = inside[:, best]
    if inl.sum() < settings.min_points:
        return None, int(inl.sum())
    on = points[inl]
    centre = on.mean(axis=0)
    normal = np.linalg.svd(on - centre, full_matrices=False)[2][2]  # V only: U would be [k, k]
    normal = normal if normal[1] >= 0 else -normal
    height = float(normal @ centre)
    if normal[1] < cos_tilt or height <= 0:
        return None, int(inl.sum())
    return height, int(inl.sum())


class GroundScale:
    """Step lengths in metres from the road plane, pair by pair (see the module docstring).

    Args:
        tracker: the classical tracker of the frames (its ``K`` is the frames' camera).
        settings: see :class:`GroundSettings`.
    """

    def __init__(self, tracker: ClassicalVO, settings: GroundSettings = GroundSettings()) -> None:
        self.tracker = tracker
        self.settings = settings
        self._masks: dict[tuple[int, int], np.ndarray] = {}
        self._rng = np.random.default_rng(settings.seed)

    def reset(self) -> None:
        """Start the RANSAC draws again (a new sequence)."""
        self._rng = np.random.default_rng(self.settings.seed)

    def _mask(self, size: tuple[int, int]) -> np.ndarray:
        if size not in self._masks:
            self._masks[size] = road_region(self.tracker.K, size, self.settings)
        return self._masks[size]

    def track(self, img0: np.ndarray, img1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The road region's corners in ``img0`` and where they went in ``img1`` (``[M, 2]`` each)."""
        mask = self._mask((img0.shape[1], img0.shape[0]))
        return self.tracker.track(img0, img1, mask=mask, settings=self.settings.tracking)

    def estimate(self, img0: np.ndarray, img1: np.ndarray, motion: MotionEstimate,
                 tracks: tuple[np.ndarray, np.ndarray] | None = None) -> GroundEstimate:
        """The road plane of a pair of decoded frames whose motion is ``motion``; ``tracks``: the
        pair's road tracks when already found (:meth:`track`, e.g. in another thread)."""
        if not motion.ok:
            return GroundEstimate(None, 0, 0, "geometry")
        assert motion.R is not None and motion.t is not None
        p0, p1 = tracks if tracks is not None else self.track(img0, img1)
        points = _triangulate(p0, p1, self.tracker.K, motion.R, motion.t) if len(p0) else np.zeros((0, 3))
        if len(points) < self.settings.min_points:
            return GroundEstimate(None, len(points), 0, "points")
        height, inliers = plane_height(points, self.settings, self._rng)
        if height is None:
            return GroundEstimate(None, len(points), inliers, "plane")
        return GroundEstimate(height, len(points), inliers)

    def step(self, estimate: GroundEstimate) -> float | None:
        """The step length in metres of a pair's plane (None without one)."""
        return None if estimate.height is None else self.settings.camera_height / estimate.height
