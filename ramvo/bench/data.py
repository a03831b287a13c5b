"""The inputs of the measured rows: KITTI frames when a folder is given, generated ones
otherwise, and neutral statistics and calibration to go with them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..data.kitti import read_image_folder, read_p0
from ..data.preprocess import ImageStats
from ..data.targets import TargetStats
from ..errors import RamvoError
from .options import NO_KITTI

FOCAL_PX = 718.856
"""KITTI 00's focal length in pixels: the calibration of generated frames."""


def kitti_frames(root: Path | None, sequence: str = "00") -> list[Path]:
    """The frame files of ``root/sequences/<sequence>/image_0`` (empty if absent or no root)."""
    if root is None:
        return []
    folder = root / "sequences" / sequence / "image_0"
    if not folder.is_dir():
        return []
    try:
        return list(read_image_folder(folder))
    except RamvoError:
        return []


def synthetic_frames(n: int, height: int = 376, width: int = 1241, seed: int = 0) -> list[np.ndarray]:
    """``n`` uint8 frames of a smooth random texture sliding sideways (KITTI's size), for
    when no real frames are at hand: trackable corners, some parallax."""
    rng = np.random.default_rng(seed)
    big = rng.integers(0, 256, size=(height + 64, width + 3 * n + 64), dtype=np.uint8)
    big = cv2.GaussianBlur(big, (0, 0), 2.0)
    big = cv2.normalize(big, None, 0, 255, cv2.NORM_MINMAX)
    return [np.ascontiguousarray(big[32:32 + height, 32 + 3 * k:32 + 3 * k + width])
            for k in range(n)]


def generated_source(root: Path | None, kind: str) -> str:
    """How a row describes generated frames: ``kind``, and why when no KITTI folder was given."""
    return kind if root is not None else f"{kind} ({NO_KITTI})"


def frame_files(n: int, root: Path | None, workdir: Path) -> tuple[list[Path], str]:
    """``n`` frame files: the first KITTI 00 frames when present, else generated PNGs
    written to ``workdir``. Returns the files and a description of the source."""
    real = kitti_frames(root)[:n]
    if real:
        kinds = ",".join(sorted({p.suffix.lstrip(".") for p in real}))
        return real, f"KITTI 00 ({kinds})"
    paths = []
    for k, img in enumerate(synthetic_frames(n)):
        p = workdir / f"{k:06d}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths, generated_source(root, "generated png")


def neutral_stats() -> tuple[ImageStats, TargetStats]:
    """Neutral normalisation statistics for timing an untrained model."""
    return ImageStats(mean=100.0, std=60.0), TargetStats(mean=np.zeros(6), std=np.ones(6))


def calibration(path: Path | None, shape: tuple[int, ...]) -> np.ndarray:
    """The camera of ``path`` (a KITTI ``calib.txt``) or, without one, a camera matrix with KITTI
    00's focal length and the principal point at the centre of frames of ``shape``."""
    if path is not None and path.is_file():
        return read_p0(path)
    h, w = shape[:2]
    return np.array([[FOCAL_PX, 0.0, w / 2], [0.0, FOCAL_PX, h / 2], [0.0, 0.0, 1.0]])


__all__ = ["kitti_frames", "synthetic_frames", "generated_source", "frame_files", "neutral_stats",
           "calibration"]
