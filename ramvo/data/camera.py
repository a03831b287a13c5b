"""Pinhole cameras: the one a model was trained with, the user's, and resampling between them.

A learned VO model knows one camera, the one of its training frames (KITTI 00's left
camera: ``fx = fy = 718.856``, ``cx = 607.19``, ``cy = 185.22`` at 1241x376), and one frame
rate (10 Hz). Frames of another camera are resampled into the model's camera
(:func:`resample`) before the usual preprocessing, so that each pixel sees the ray it
would have seen in training: the frame is scaled by the ratio of the focal lengths, its
principal point moved onto the model's, and what falls outside the model's view is cropped,
what the frame does not cover padded with its edge pixels.

Pixel ``(u, v)`` (integers at pixel centres) sees the ray ``((u - cx) / fx, (v - cy) / fy, 1)``
in the camera frame (x right, y down, z forward), as in KITTI and :mod:`ramvo.synth.render`.

Calibration files (:func:`read_camera`) hold one of:

- a KITTI ``calib.txt``: the line ``P0: <12 numbers>``, the 3x4 projection ``K [I | t]``
  of the left camera (other lines are ignored);
- one line ``fx fy cx cy`` (pixels), DPVO's calibration file without distortion.

Blank lines and ``#`` lines are skipped. Neither format gives the image size: it is the
size of the frames the calibration belongs to.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Protocol, Sequence

import cv2
import numpy as np

from ..errors import CalibrationError

log = logging.getLogger(__name__)

__all__ = [
    "Camera",
    "KITTI_CAMERA",
    "KITTI_RATE_HZ",
    "Resampling",
    "read_camera",
    "read_calib",
    "parse_projection",
    "camera_from_projection",
    "frame_rate",
    "training_camera",
    "same_size",
    "resample",
    "rate_step",
]

#: Frame rate of KITTI's odometry sequences (and of ``ramvo synth``).
KITTI_RATE_HZ = 10.0
#: Relative size difference below which two frame sizes count as the same (KITTI's 1241x376
#: and 1242x375 do; 1226x370 does not).
SIZE_TOLERANCE = 0.01
#: A frame rate within this ratio of the model's is used as it is.
RATE_BAND = (0.8, 1.25)

_FORMATS = "a KITTI calib.txt (a line 'P0: <12 numbers>') or one line 'fx fy cx cy' in pixels"


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (pixels) and the image size they belong to (KITTI 00's camera 0 by default)."""

    width: int = 1241
    height: int = 376
    fx: float = 718.856
    fy: float = 718.856
    cx: float = 607.1928
    cy: float = 185.2157

    @property
    def K(self) -> np.ndarray:
        """``[3, 3]`` intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return (self.width, self.height)

    def describe(self) -> str:
        """``fx 718.9, fy 718.9, cx 607.2, cy 185.2 at 1241x376``."""
        return (f"fx {self.fx:.1f}, fy {self.fy:.1f}, cx {self.cx:.1f}, cy {self.cy:.1f} "
                f"at {self.width}x{self.height}")

    def resized(self, width: int, height: int) -> Camera:
        """The same camera for its frames resized to ``width x height`` (as ``cv2.resize`` does).

        ``fx`` and ``cx`` scale by ``s = width / self.width``, ``fy`` and ``cy`` by
        ``height / self.height``, with pixel centres at integers: ``c' = (c + 0.5) s - 0.5``.
        Raises :class:`CalibrationError` unless both sizes are positive whole numbers.
        """
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise CalibrationError(f"a resized camera needs a positive whole-number {name}, got {value!r}")
        sx, sy = int(width) / self.width, int(height) / self.height
        return Camera(int(width), int(height), self.fx * sx, self.fy * sy,
                      (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "camera") -> Camera:
        """The inverse of :meth:`to_dict`; a :class:`CalibrationError` for missing or bad fields."""
        names = [f.name for f in fields(cls)]
        if not isinstance(data, dict) or sorted(data) != sorted(names):
            raise CalibrationError(f"{where}: a camera needs exactly the fields {', '.join(names)}, got {data!r}")
        try:
            cam = cls(width=int(data["width"]), height=int(data["height"]),
                      **{k: float(data[k]) for k in ("fx", "fy", "cx", "cy")})
        except (TypeError, ValueError):
            raise CalibrationError(f"{where}: camera fields must be numbers, got {data!r}") from None
        return _checked(cam, where)


KITTI_CAMERA = Camera()


def _checked(cam: Camera, where: str) -> Camera:
    """``cam`` if its numbers make a camera that can see its own frames, else a one-line error."""
    if cam.width < 1 or cam.height < 1:
        raise CalibrationError(f"{where}: image size {cam.width}x{cam.height} is not positive")
    values = (cam.fx, cam.fy, cam.cx, cam.cy)
    if not all(math.isfinite(v) for v in values):
        raise CalibrationError(f"{where}: fx, fy, cx, cy must be finite numbers, got {values}")
    if cam.fx <= 0 or cam.fy <= 0:
        raise CalibrationError(f"{where}: the focal lengths fx, fy must be positive, got {cam.fx:g}, {cam.fy:g}")
    if not (0 <= cam.cx <= cam.width - 1 and 0 <= cam.cy <= cam.height - 1):
        raise CalibrationError(
            f"{where}: the principal point ({cam.cx:g}, {cam.cy:g}) lies outside the {cam.width}x{cam.height} "
            "frames; is the calibration for another image size (scale fx fy cx cy with the frames)?"
        )
    return cam


# ------------------------------------------------------------------ calibration files


def parse_projection(text: str, where: str | os.PathLike[str]) -> np.ndarray | None:
    """The ``P0:`` line of a KITTI ``calib.txt`` as ``[3, 4]`` float64, or None when there is none."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        key, sep, rest = line.strip().lstrip("\ufeff").partition(":")
        if not sep or key.strip() != "P0":
            continue
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise CalibrationError(f"{where}, line {lineno}: P0 holds a word that is not a number") from None
        if values.size != 12 or not np.all(np.isfinite(values)):
            raise CalibrationError(f"{where}, line {lineno}: P0 needs 12 finite numbers, found {values.size}")
        return values.reshape(3, 4)
    return None


def camera_from_projection(P: np.ndarray, size: tuple[int, int], where: str = "P0") -> Camera:
    """The camera of a 3x4 projection ``K [I | t]`` for frames of ``size = (width, height)``."""
    P = np.asarray(P, dtype=np.float64)
    if P.shape != (3, 4) or not np.allclose(P[2, :3], (0.0, 0.0, 1.0)) or abs(P[1, 0]) > 1e-9:
        raise CalibrationError(f"{where} is not a pinhole projection K [I | t] (third row 0 0 1 t)")
    if abs(P[0, 1]) > 1e-6 * abs(P[0, 0]):
        raise CalibrationError(f"{where} has a skew ({P[0, 1]:g}); only cameras without skew are supported")
    return _checked(Camera(int(size[0]), int(size[1]), float(P[0, 0]), float(P[1, 1]), float(P[0, 2]),
                           float(P[1, 2])), str(where))


def read_camera(path: str | os.PathLike[str], size: tuple[int, int]) -> Camera:
    """The camera of a calibration file (see the module docstring) for frames of ``size = (width, height)``.

    Raises :class:`CalibrationError` naming the file (and line) for a missing or unreadable
    file, a format that is neither of the two, or numbers that make no camera for ``size``.
    """
    p = Path(path)
    if not p.is_file():
        state = "is a folder" if p.is_dir() else "is not a regular file" if p.exists() else "does not exist"
        raise CalibrationError(f"calibration file {p} {state}; give {_FORMATS}")
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration file {p}: {exc.strerror or exc}") from None
    P0 = parse_projection(text, p)
    if P0 is not None:
        return camera_from_projection(P0, size, f"{p}: P0")
    stripped = ((n, line.strip().lstrip("\ufeff")) for n, line in enumerate(text.splitlines(), start=1))
    lines = [(n, line) for n, line in stripped if line and not line.startswith("#")]
    if len(lines) != 1:
        found = "is empty" if not lines else f"has {len(lines)} lines and no 'P0:' line"
        raise CalibrationError(f"calibration file {p} {found}; give {_FORMATS}")
    lineno, line = lines[0]
    try:
        values = [float(v) for v in line.replace(",", " ").split()]
    except ValueError:
        raise CalibrationError(
            f"{p}, line {lineno}: {line[:40]!r} is not four numbers; write your camera's focal lengths and "
            "principal point in pixels, e.g. '718.856 718.856 607.19 185.22' (or give a KITTI calib.txt)"
        ) from None
    if len(values) > 4:
        raise CalibrationError(
            f"{p}, line {lineno}: {len(values)} numbers; distortion coefficients after 'fx fy cx cy' are not "
            "supported (undistort the frames first and give the 4 numbers of the undistorted camera)"
        )
    if len(values) != 4:
        raise CalibrationError(f"{p}, line {lineno}: {len(values)} numbers where 'fx fy cx cy' needs 4")
    fx, fy, cx, cy = values
    return _checked(Camera(int(size[0]), int(size[1]), fx, fy, cx, cy), str(p))


def read_calib(path: str | os.PathLike[str], size: tuple[int, int]) -> Camera:
    """Deprecated name of :func:`read_camera` (it returns a :class:`Camera`, not a matrix)."""
    import warnings

    warnings.warn("ramvo.read_calib is deprecated; use ramvo.read_camera (same arguments)",
                  DeprecationWarning, stacklevel=2)
    return read_camera(path, size)


# ------------------------------------------------------------------ the training data's camera


class RecordedSequence(Protocol):
    """What :func:`training_camera` reads of a sequence (a :class:`~ramvo.data.cache.CachedSequence`)."""

    name: str
    P0: np.ndarray
    times: np.ndarray
    source_size: tuple[int, int]


def frame_rate(times: np.ndarray) -> float:
    """Frames per second of timestamps ``[N]`` (the median step); :data:`KITTI_RATE_HZ` for fewer than 2."""
    steps = np.diff(np.asarray(times, dtype=np.float64))
    steps = steps[np.isfinite(steps) & (steps > 0)]
    return float(1.0 / np.median(steps)) if steps.size else KITTI_RATE_HZ


def training_camera(sequences: Sequence[RecordedSequence]) -> tuple[Camera | None, float]:
    """The camera and frame rate of the first training sequence.

    Sequences whose camera or rate differ (by more than 1 %) are named in a warning; the
    camera is None when the first sequence's frame size is unknown.
    """
    first = sequences[0]
    fps = frame_rate(first.times)
    if first.source_size[0] <= 0:
        log.warning("sequence %s: the source frame size is unknown; the checkpoint stores no camera", first.name)
        return None, fps
    cam = camera_from_projection(first.P0, first.source_size, f"sequence {first.name}: P0")
    for seq in sequences[1:]:
        w, h = seq.source_size
        other = Camera(int(w), int(h), *(float(seq.P0[i, j]) for i, j in ((0, 0), (1, 1), (0, 2), (1, 2))))
        if not _same_camera(cam, other):
            log.warning("training sequence %s has another camera (%s) than %s (%s); the checkpoint stores %s's",
                        seq.name, other.describe(), first.name, cam.describe(), first.name)
        rate = frame_rate(seq.times)
        if abs(rate / fps - 1.0) > SIZE_TOLERANCE:
            log.warning("training sequence %s runs at %.3g Hz, %s at %.3g Hz; the checkpoint stores %.3g Hz",
                        seq.name, rate, first.name, fps, fps)
    return cam, fps


def _same_camera(a: Camera, b: Camera) -> bool:
    return a.size == b.size and all(
        abs(x - y) <= SIZE_TOLERANCE * a.fx for x, y in zip((a.fx, a.fy, a.cx, a.cy), (b.fx, b.fy, b.cx, b.cy))
    )


def same_size(size: tuple[int, int], cam: Camera) -> bool:
    """Whether frames of ``size = (width, height)`` have ``cam``'s size, within :data:`SIZE_TOLERANCE`."""
    return all(abs(s / c - 1.0) <= SIZE_TOLERANCE for s, c in zip(size, cam.size))


# ------------------------------------------------------------------ resampling


@dataclass(frozen=True)
class Resampling:
    """The mapping of frames of camera ``src`` into camera ``dst`` (see :func:`resample`).

    A source pixel ``u`` lands at ``(u - src.cx) * dst.fx / src.fx + dst.cx`` (and likewise
    for ``v``): the pixel of ``dst`` that sees the same ray.
    """

    src: Camera
    dst: Camera

    @property
    def scale(self) -> tuple[float, float]:
        """``(dst.fx / src.fx, dst.fy / src.fy)``: destination pixels per source pixel."""
        return (self.dst.fx / self.src.fx, self.dst.fy / self.src.fy)

    @property
    def matrix(self) -> np.ndarray:
        """``[2, 3]`` affine map from source to destination pixel coordinates."""
        sx, sy = self.scale
        return np.array([[sx, 0.0, self.dst.cx - sx * self.src.cx], [0.0, sy, self.dst.cy - sy * self.src.cy]])

    def _edges(self, axis: int) -> tuple[float, float, float, float]:
        """Padding (destination pixels) and cropping (source pixels) at both ends of ``axis`` (0: x)."""
        s = self.scale[axis]
        n_src, n_dst = self.src.size[axis], self.dst.size[axis]
        lo = self.matrix[axis, 2] - 0.5 * s  # where the source frame's edges land (pixel edges at +-0.5)
        hi = self.matrix[axis, 2] + (n_src - 0.5) * s
        return (max(0.0, lo + 0.5), max(0.0, n_dst - 0.5 - hi),
                max(0.0, -0.5 - lo) / s, max(0.0, hi - (n_dst - 0.5)) / s)

    def _sides(self, first: int) -> tuple[int, int, int, int]:
        """(left, right, top, bottom) of the padding (``first = 0``) or the cropping (2), rounded."""
        x, y = self._edges(0), self._edges(1)
        return (round(x[first]), round(x[first + 1]), round(y[first]), round(y[first + 1]))

    @property
    def padded(self) -> tuple[int, int, int, int]:
        """Pixels of the destination view (left, right, top, bottom) that the frame does not cover."""
        return self._sides(0)

    @property
    def cropped(self) -> tuple[int, int, int, int]:
        """Pixels of the source frame (left, right, top, bottom) outside the destination view."""
        return self._sides(2)

    def describe(self) -> str:
        """One line: the scale, what is cropped of each frame and what is padded."""
        sx, sy = self.scale
        scale = f"x{sx:.3f}" if abs(sx - sy) < 5e-4 else f"x{sx:.3f} wide, x{sy:.3f} high"
        ex, ey = self._edges(0), self._edges(1)
        kept = (1 - (ex[2] + ex[3]) / self.src.width) * (1 - (ey[2] + ey[3]) / self.src.height)
        covered = (1 - (ex[0] + ex[1]) / self.dst.width) * (1 - (ey[0] + ey[1]) / self.dst.height)
        crop = _sides(self.cropped)
        pad = _sides(self.padded)
        return (
            f"frames scaled {scale} into the model's camera ({self.dst.describe()}); "
            + (f"cropped {crop} px of each frame ({100 * (1 - kept):.0f} % of it unseen)" if crop else "nothing cropped")
            + "; "
            + (f"padded {pad} px with edge pixels ({100 * (1 - covered):.0f} % of the model's view)"
               if pad else "no padding")
        )

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``uint8 [src.height, src.width]`` -> ``uint8 [dst.height, dst.width]``.

        A reduction (``dst.fx < src.fx``) is area-averaged first, like the training resize,
        so that fine texture does not alias; the rest is a bilinear affine warp.
        """
        if image.shape[:2] != (self.src.height, self.src.width):
            raise CalibrationError(
                f"a {image.shape[1]}x{image.shape[0]} frame does not fit the calibration of "
                f"{self.src.width}x{self.src.height} frames"
            )
        A = np.vstack([self.matrix, [0.0, 0.0, 1.0]])
        sx, sy = self.scale
        if sx < 1.0 or sy < 1.0:
            w = max(1, round(self.src.width * min(sx, 1.0)))
            h = max(1, round(self.src.height * min(sy, 1.0)))
            kx, ky = w / self.src.width, h / self.src.height  # cv2.resize: u' = (u + 0.5) k - 0.5
            shrink = np.array([[kx, 0.0, 0.5 * kx - 0.5], [0.0, ky, 0.5 * ky - 0.5], [0.0, 0.0, 1.0]])
            image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
            A = A @ np.linalg.inv(shrink)
        return cv2.warpAffine(image, A[:2], self.dst.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _sides(amounts: tuple[int, int, int, int]) -> str:
    """``'12 left, 3 bottom'`` of (left, right, top, bottom), the nonzero ones."""
    return ", ".join(f"{v} {side}" for v, side in zip(amounts, ("left", "right", "top", "bottom")) if v)


def resample(image: np.ndarray, src: Camera, dst: Camera) -> tuple[np.ndarray, Resampling]:
    """A frame of camera ``src`` as camera ``dst`` would see it, and the mapping used
    (``mapping.describe()`` says what was cropped and padded)."""
    mapping = Resampling(src, dst)
    return mapping.apply(image), mapping


# ------------------------------------------------------------------ frame rate


def rate_step(fps: float, model_fps: float) -> tuple[int, str | None]:
    """Which frames of a ``fps`` stream to keep for a model trained at ``model_fps``.

    Returns ``(k, warning)``: keep one frame in ``k``. ``k`` is the whole number that brings
    ``fps / k`` closest (in ratio) to the model's rate, if that rate is within
    :data:`RATE_BAND` of it (30 Hz: 3; 25 Hz: 3, so 8.3 Hz; 20 Hz: 2), else 1, and then
    ``warning`` is a line when ``fps`` itself is outside the band (15 Hz, 5 Hz); else None.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise CalibrationError(f"the frame rate must be a positive number of frames per second, got {fps:g}")
    ratio = fps / model_fps
    k = min({max(1, math.floor(ratio)), max(1, math.ceil(ratio))}, key=lambda n: abs(math.log(ratio / n)))
    if RATE_BAND[0] <= ratio / k <= RATE_BAND[1]:
        return k, None
    if RATE_BAND[0] <= ratio <= RATE_BAND[1]:
        return 1, None
    far = " and from its multiples" if ratio > 1 else ""
    motion = "smaller" if ratio > 1 else "larger"
    return 1, (f"frames at {fps:g} Hz are far from the model's {model_fps:g} Hz{far}: the motion between frames "
               f"is {motion} than the model has seen, so expect wrong scale and rotations; give frames at about "
               f"{model_fps:g} Hz")
