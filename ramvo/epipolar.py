"""Metric monocular VO: epipolar geometry for the shape, RAM-VO for the scale.

One camera measures its rotation and the direction of its translation well (KLT tracks
and the essential matrix, :mod:`ramvo.baselines.classical`), but never how far it moved:
the step length is lost in the projection. A learned model such as RAM-VO gives metres,
but reads small rotations poorly on drives it has not seen. :class:`EpipolarOdometry`
joins them, per pair of consecutive frames:

- rotation ``R`` and unit translation direction ``t`` from the essential matrix of the
  tracks between the two frames (in the frames' own camera, at their own resolution);
- the step length from RAM-VO's relative pose of the same pair (``||t_ramvo||``, metres),
  optionally smoothed over time, or from the road plane at the camera's known height
  (:mod:`ramvo.ground`), RAM-VO's where the plane is not found (:attr:`EpipolarSettings.scale`);
- where the geometry fails (too few tracks, too little parallax, too few cheirality
  inliers: a near pure rotation), RAM-VO's own rotation and direction; how often, and
  why, is counted in :attr:`EpipolarPrediction.reasons`.

Frame pipeline (:meth:`EpipolarOdometry.predict`): a thread decodes and preprocesses the
frames for the model, a second thread tracks them (with the ``"ground"`` scale a thread
before it tracks the road region), and the caller's thread runs the model, so they overlap
on a multi-core CPU (OpenCV and PyTorch release the GIL).
"""

from __future__ import annotations

import itertools
import logging
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .baselines.classical import ClassicalSettings, ClassicalVO, MotionEstimate, estimate_motion
from .data.camera import Camera
from .errors import PredictError
from .geometry import integrate, pose_to_vector, vector_to_pose
from .ground import GroundEstimate, GroundScale, GroundSettings
from .prefetch import prefetch
from .predict import Odometry, Prediction, pair_batches
from .progress import progress_bar

log = logging.getLogger(__name__)

__all__ = ["EpipolarSettings", "EpipolarPrediction", "EpipolarOdometry", "SCALES", "join_motion",
           "smooth_steps"]

#: How the step length of each pair is chosen (:attr:`EpipolarSettings.scale`).
SCALES = ("pair", "smooth", "ground")

#: The tracking settings of the epipolar engine: the classical baseline's, with fewer corners
#: (1,000 instead of 2,000: the rotation is as good on KITTI, tracking twice as fast) and an
#: 11-pixel Lucas-Kanade window instead of 15 (the main tracks and the road's: rotation and road
#: plane as good on the four shared drives, each tracking 0.5-0.6 of the CPU time;
#: ``scripts/tracking_probe.py``, docs/runs/tracking-window).
TRACKING = ClassicalSettings(max_corners=1000, lk_window=11)


@dataclass(frozen=True)
class EpipolarSettings:
    """Parameters of :class:`EpipolarOdometry`."""

    tracking: ClassicalSettings = TRACKING
    """Corners, tracker and robust estimator of the geometric half."""
    scale: str = "pair"
    """``"pair"``: each pair's step length is RAM-VO's for that pair; ``"smooth"``: the
    exponentially smoothed RAM-VO speed (a car's speed changes slowly), with
    :attr:`smooth_alpha` the weight of the newest pair; ``"ground"``: the road plane seen at
    the camera's height (:attr:`ground`), RAM-VO's step where no plane is found."""
    smooth_alpha: float = 0.3
    """Weight of the newest pair in the ``"smooth"`` scale (1: no smoothing)."""
    ground: GroundSettings = GroundSettings()
    """The road plane of the ``"ground"`` scale (camera height, road region, RANSAC)."""

    def __post_init__(self) -> None:
        if self.scale not in SCALES:
            raise PredictError(f"unknown scale {self.scale!r}; choose one of {', '.join(SCALES)}")
        if not 0.0 < self.smooth_alpha <= 1.0:
            raise PredictError(f"smooth_alpha must be in (0, 1], got {self.smooth_alpha}")


@dataclass
class EpipolarPrediction(Prediction):
    """A :class:`~ramvo.predict.Prediction` of :class:`EpipolarOdometry`, with what each half did.

    ``relative`` holds the joined relative poses; ``learned [N-1, 6]`` RAM-VO's own.
    """

    learned: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """``[N-1, 6]`` RAM-VO's relative poses (roll, pitch, yaw, x, y, z)."""
    geometric: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """``[N-1]`` whether the pair's rotation and direction came from the essential matrix
    (False: the geometry failed and RAM-VO's were used)."""
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """``[N-1]`` the step length of each pair (metres)."""
    tracks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """``[N-1]`` good tracks of each pair."""
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """``[N-1]`` cheirality inliers of each pair (0 where the geometry failed)."""
    reasons: dict[str, int] = field(default_factory=dict)
    """Failures of the geometry by reason (``tracks``, ``parallax``, ``essential``, ``inliers``)."""
    ground: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """``[N-1]`` whether the pair's step length came from the road plane (scale ``"ground"``)."""
    ground_reasons: dict[str, int] = field(default_factory=dict)
    """Pairs without a road plane by reason (``geometry``, ``points``, ``plane``; scale ``"ground"``)."""

    @property
    def fallbacks(self) -> int:
        """Pairs that took RAM-VO's rotation and direction."""
        return int((~self.geometric).sum())


def smooth_steps(lengths: np.ndarray, alpha: float) -> np.ndarray:
    """Causal exponential smoothing of step lengths ``[P]``: ``s_k = a l_k + (1 - a) s_{k-1}``."""
    out = np.empty(len(lengths), dtype=np.float64)
    s = None
    for k, v in enumerate(np.asarray(lengths, dtype=np.float64)):
        s = v if s is None else alpha * v + (1.0 - alpha) * s
        out[k] = s
    return out


def join_motion(learned: np.ndarray, estimate: MotionEstimate | None, step: float) -> tuple[np.ndarray, bool]:
    """The relative pose ``[4, 4]`` of one pair: the estimate's rotation and direction at length
    ``step`` where the geometry succeeded, else RAM-VO's ``learned [4, 4]`` rescaled to ``step``;
    and whether the geometry was used."""
    rel = np.eye(4)
    if estimate is not None and estimate.ok:
        rel[:3, :3] = estimate.R
        rel[:3, 3] = estimate.t * step
        return rel, True
    rel[:3, :3] = learned[:3, :3]
    t = learned[:3, 3]
    n = float(np.linalg.norm(t))
    rel[:3, 3] = t * (step / n) if n > 0 else t
    return rel, False


class EpipolarOdometry:
    """RAM-VO's step lengths on the rotation and direction of epipolar geometry.

    Args:
        vo: the learned model (:class:`~ramvo.predict.Odometry`, either engine); its
            ``camera`` (the frames' camera) is set to ``camera``.
        camera: the frames' camera as given (the geometry needs it; see
            :func:`ramvo.data.camera.read_camera`).
        settings: see :class:`EpipolarSettings`.
    """

    def __init__(self, vo: Odometry, camera: Camera, settings: EpipolarSettings = EpipolarSettings()) -> None:
        self.vo = vo
        self.camera = camera
        if vo.camera is None and camera != vo.model_camera:
            vo.camera = camera  # the model sees the frames through the same calibration
        self.settings = settings
        K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])
        self.tracker = ClassicalVO(K, settings.tracking)
        self.ground = GroundScale(self.tracker, settings.ground) if settings.scale == "ground" else None
        self.reset()

    def frame_step(self, fps: float | None) -> int:
        return self.vo.frame_step(fps)

    def reset(self) -> None:
        """Forget the streaming state."""
        self.vo.reset()
        self._prev_gray: np.ndarray | None = None
        self._prev_input: np.ndarray | None = None
        self._pose = np.eye(4)
        self._speed: float | None = None
        self._count = 0
        if self.ground is not None:
            self.ground.reset()

    def _check_size(self, gray: np.ndarray) -> None:
        if (gray.shape[1], gray.shape[0]) != self.camera.size:
            raise PredictError(
                f"frames are {gray.shape[1]}x{gray.shape[0]} but the calibration is for {self.camera.width}x"
                f"{self.camera.height} frames; give the calibration of frames of this size"
            )

    def _geometry(self, prev: np.ndarray, cur: np.ndarray, road: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[MotionEstimate, GroundEstimate | None]:
        """The essential-matrix estimate of a pair of decoded frames, and its road plane
        (scale ``"ground"`` only; ``road``: its road tracks when already found)."""
        p0, p1 = self.tracker.track(prev, cur)
        motion = estimate_motion(p0, p1, self.tracker.K, self.settings.tracking)
        return motion, (None if self.ground is None else self.ground.estimate(prev, cur, motion, road))

    def _plane_step(self, plane: GroundEstimate | None, fallback: float) -> float:
        """The road plane's step length where one was found (scale ``"ground"``), else ``fallback``."""
        step = None if self.ground is None or plane is None else self.ground.step(plane)
        return fallback if step is None else step

    def _step_length(self, learned: np.ndarray, plane: GroundEstimate | None) -> float:
        length = float(np.linalg.norm(learned[:3, 3]))
        if self.settings.scale == "smooth":
            a = self.settings.smooth_alpha
            self._speed = length if self._speed is None else a * length + (1.0 - a) * self._speed
            return self._speed
        return self._plane_step(plane, length)

    # ------------------------------------------------------------------ public
    def predict(self, frames: Iterable[np.ndarray | str | os.PathLike[str]], batch_size: int = 8,
                progress: bool = False, total: int | None = None, fps: float | None = None) -> EpipolarPrediction:
        """Poses of a whole sequence (see :meth:`ramvo.predict.Odometry.predict`)."""
        k = self.frame_step(fps)
        frames = itertools.islice(frames, 0, None, k)
        total = None if total is None else -(-total // k)
        self.reset()
        vo = self.vo
        depth = vo.prefetch_depth

        def decode(item: tuple[int, object]) -> tuple[np.ndarray, np.ndarray]:
            i, frame = item
            gray = vo._gray(frame, i)  # noqa: SLF001 - the model's own decoding
            if i == 0:
                self._check_size(gray)
            return gray, vo._prepare_gray(gray, vo._where(frame, i))  # noqa: SLF001

        prev: list[np.ndarray | None] = [None]
        road_prev: list[np.ndarray | None] = [None]
        estimates: list[MotionEstimate] = []
        planes: list[GroundEstimate | None] = []
        Road = tuple[np.ndarray, np.ndarray] | None

        def road(item: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, Road]:
            """The frame with its pair's road tracks (scale "ground"; this thread only)."""
            gray, inp = item
            tracks = None
            if self.ground is not None and road_prev[0] is not None:
                tracks = self.ground.track(road_prev[0], gray)
            road_prev[0] = gray
            return gray, inp, tracks

        def track(item: tuple[np.ndarray, np.ndarray, Road]) -> np.ndarray:
            """The model input of a frame, its pair's estimate kept in order (this thread only)."""
            gray, inp, tracks = item
            if prev[0] is not None:
                motion, plane = self._geometry(prev[0], gray, tracks)
                estimates.append(motion)
                planes.append(plane)
            prev[0] = gray
            return inp

        it = iter(enumerate(frames))
        first = next(it, None)
        if first is None:
            raise PredictError("need at least 2 frames to estimate motion, got 0")
        head = [track(road(decode(first)))]
        decoded = prefetch(it, decode, depth)
        if self.ground is not None:  # the road tracks in a thread of their own
            stream = itertools.chain(head, prefetch(prefetch(decoded, road, depth), track, depth))
        else:
            stream = itertools.chain(head, prefetch(decoded, lambda item: track((*item, None)), depth))
        vectors: list[np.ndarray] = []
        count = [0]
        with progress_bar(total=total, disable=not progress, unit="frame", desc="predict") as bar:
            for batch in pair_batches(stream, batch_size, count, bar.update):
                vectors.append(vo._run(batch)[0])  # noqa: SLF001
        n = count[0]
        if n < 2:
            raise PredictError(f"need at least 2 frames to estimate motion, got {n}")
        learned_vec = np.concatenate(vectors)
        learned = vector_to_pose(learned_vec)
        lengths = np.linalg.norm(learned[:, :3, 3], axis=1)
        steps = smooth_steps(lengths, self.settings.smooth_alpha) if self.settings.scale == "smooth" else lengths
        steps = np.array([self._plane_step(p, float(s)) for p, s in zip(planes, steps)], dtype=np.float64)
        rels, used = [], []
        for rel_l, est, step in zip(learned, estimates, steps):
            rel, ok = join_motion(rel_l, est, float(step))
            rels.append(rel)
            used.append(ok)
        rel_arr = np.array(rels).reshape(-1, 4, 4)
        self.reset()
        return EpipolarPrediction(
            poses=integrate(rel_arr), relative=pose_to_vector(rel_arr), locations=None, sigma=None,
            indices=np.arange(n, dtype=np.int64) * k, learned=learned_vec, geometric=np.array(used, dtype=bool),
            steps=steps, tracks=np.array([e.tracks for e in estimates], dtype=np.int64),
            inliers=np.array([e.inliers for e in estimates], dtype=np.int64),
            reasons=dict(Counter(e.reason for e in estimates if not e.ok)),
            ground=np.array([p is not None and p.ok for p in planes], dtype=bool),
            ground_reasons=dict(Counter(p.reason for p in planes if p is not None and not p.ok)),
        )

    def step(self, frame: np.ndarray | str | os.PathLike[str]) -> np.ndarray:
        """Feed one frame; return the current camera-to-world pose ``[4, 4]`` (identity for the first)."""
        vo = self.vo
        gray = vo._gray(frame, self._count)  # noqa: SLF001
        if self._count == 0:
            self._check_size(gray)
        inp = vo._prepare_gray(gray, vo._where(frame, self._count))  # noqa: SLF001
        self._count += 1
        if self._prev_gray is not None and self._prev_input is not None:
            est, plane = self._geometry(self._prev_gray, gray)
            learned = vector_to_pose(vo._run([np.stack([self._prev_input, inp])])[0][0])  # noqa: SLF001
            rel, _ = join_motion(learned, est, self._step_length(learned, plane))
            self._pose = self._pose @ rel
        self._prev_gray, self._prev_input = gray, inp
        return self._pose.copy()
