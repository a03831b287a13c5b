"""Read and write trajectories in the KITTI and TUM text formats.

KITTI: one pose a line, 12 numbers, the row-major 3x4 matrix ``[R | t]`` of
the camera-to-world transform. TUM: ``t tx ty tz qx qy qz qw`` a line.

Readers are strict where it matters and forgiving where it is harmless: blank
lines, ``#`` comment lines and a UTF-8 byte-order mark are skipped; a path or an
open text file is accepted; anything else that is wrong (column count, a word,
NaN or inf, a rotation block that is not a rotation, an empty or binary file,
a missing path, a folder) raises :class:`TrajectoryError` that names the file,
the line and the fix.

Writers use the shortest ``repr`` of each float, which reads back exactly, and
write atomically when given a path.
"""

from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Literal, TextIO, Union

import numpy as np

from .errors import TrajectoryError
from .fileio import atomic_open, check_output_path
from .geometry import (
    matrix_from_quat,
    quat_from_matrix,
    rotation_defect,
    to_homogeneous,
)

logger = logging.getLogger(__name__)

__all__ = [
    "ROTATION_TOL",
    "Trajectory",
    "read_kitti",
    "write_kitti",
    "read_tum",
    "write_tum",
    "load_trajectory",
    "save_trajectory",
]

Source = Union[str, "os.PathLike[str]", TextIO]
Format = Literal["kitti", "tum"]
FORMATS: tuple[str, ...] = ("kitti", "tum")

#: Tolerance on ``max|R^T R - I|``, ``|det R - 1|`` and ``| |q| - 1 |`` when
#: reading. Loose enough for files written with 4-6 significant digits (the
#: KITTI ground truth has defects near 2e-7), tight enough to refuse a scaled
#: or sheared matrix.
ROTATION_TOL = 1e-3

_SPLIT = re.compile(r"[,\s]+")
_KITTI_HELP = ("a KITTI pose line needs 12 (row-major 3x4); a TUM line has 8 "
               "(ramvo evaluate reads TUM files with --format tum)")
_TUM_HELP = "a TUM line needs 8 (t tx ty tz qx qy qz qw); is this a KITTI file? try --format kitti"


@dataclass
class Trajectory:
    """A sequence of camera-to-world poses.

    Attributes:
        poses: ``[N, 4, 4]`` float64.
        timestamps: ``[N]`` seconds, or None (KITTI files carry none).
        path: where it was read from ("" when built in memory).
    """

    poses: np.ndarray
    timestamps: np.ndarray | None = None
    path: str = ""

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """Camera centres ``[N, 3]``."""
        return self.poses[:, :3, 3]


# ---------------------------------------------------------------- reading


def _read_text(src: Source) -> tuple[str, str]:
    """Return ``(text, name)`` of a path or an open file, BOM removed."""
    if isinstance(src, (str, os.PathLike)):
        path = Path(src)
        name = str(path)
        if not path.exists():
            raise TrajectoryError(f"{name} does not exist; check the path")
        if path.is_dir():
            raise TrajectoryError(
                f"{name} is a folder, not a trajectory file; give a file such as {path / '00.txt'}"
            )
        if not path.is_file():  # a device or a pipe (/dev/zero would never end)
            raise TrajectoryError(f"{name} is not a regular file; give a trajectory text file")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise TrajectoryError(f"cannot read {name}: {exc.strerror or exc}") from None
    else:
        name = str(getattr(src, "name", "<stream>"))
        data = src.read()
    if isinstance(data, bytes):
        if b"\x00" in data[:65536]:
            raise TrajectoryError(f"{name} is a binary file, not a text trajectory (KITTI or TUM)")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise TrajectoryError(
                f"{name} is not UTF-8 text (byte {exc.start}); it is probably a binary file, "
                "not a KITTI or TUM trajectory"
            ) from None
    else:
        text = data
        if "\x00" in text[:65536]:
            raise TrajectoryError(f"{name} is a binary file, not a text trajectory (KITTI or TUM)")
    return text.lstrip("\ufeff"), name


def _rows(text: str, name: str, ncols: int, help_text: str) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(line_number, values [ncols])`` for each data line."""
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = [t for t in _SPLIT.split(line) if t]
        values = np.empty(len(tokens))
        for i, tok in enumerate(tokens):
            try:
                v = float(tok)
            except ValueError:
                raise TrajectoryError(
                    f"{name}, line {lineno}: {tok[:40]!r} is not a number; "
                    "a trajectory line holds only numbers (comments start with #)"
                ) from None
            if not math.isfinite(v):
                raise TrajectoryError(
                    f"{name}, line {lineno}: value {i + 1} is {tok}; "
                    "poses must be finite (remove or fix that line)"
                )
            values[i] = v
        if len(tokens) != ncols:
            raise TrajectoryError(f"{name}, line {lineno}: has {len(tokens)} numbers, {help_text}")
        yield lineno, values


def _parse(src: Source, ncols: int, help_text: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Return ``(values [N, ncols], line_numbers [N], name)``; refuse an empty file."""
    text, name = _read_text(src)
    linenos: list[int] = []
    rows: list[np.ndarray] = []
    for lineno, values in _rows(text, name, ncols, help_text):
        linenos.append(lineno)
        rows.append(values)
    if not rows:
        raise TrajectoryError(f"{name} holds no pose line (empty file or only comments)")
    return np.stack(rows), np.asarray(linenos), name


def _check_rotations(R: np.ndarray, linenos: np.ndarray, name: str) -> None:
    ortho, det = rotation_defect(R)
    bad = np.flatnonzero((ortho > ROTATION_TOL) | (det > ROTATION_TOL))
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(
            f"{name}, line {int(linenos[k])}: the 3x3 block is not a rotation "
            f"(max|R^T R - I| = {ortho[k]:.3g}, det = {np.linalg.det(R[k]):.6g}, "
            f"tolerance {ROTATION_TOL:g}); write each pose as row-major [R | t] with R orthonormal"
        )


def read_kitti(src: Source) -> np.ndarray:
    """Read a KITTI pose file (path or open text file) -> ``[N, 4, 4]``."""
    values, linenos, name = _parse(src, 12, _KITTI_HELP)
    poses = to_homogeneous(values.reshape(-1, 3, 4))
    _check_rotations(poses[:, :3, :3], linenos, name)
    logger.debug("read %d KITTI poses from %s", len(poses), name)
    return poses


def read_tum(src: Source) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file -> ``(timestamps [N], poses [N, 4, 4])``.

    Quaternions must have unit norm within :data:`ROTATION_TOL`; they are
    normalised.
    """
    values, linenos, name = _parse(src, 8, _TUM_HELP)
    q = values[:, 4:8]
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > ROTATION_TOL)
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(
            f"{name}, line {int(linenos[k])}: quaternion (qx qy qz qw) has norm {norms[k]:.6g}, "
            "not 1; the line must be t tx ty tz qx qy qz qw with a unit quaternion"
        )
    poses = np.zeros((len(values), 4, 4))
    poses[:, :3, :3] = matrix_from_quat(q)
    poses[:, :3, 3] = values[:, 1:4]
    poses[:, 3, 3] = 1.0
    logger.debug("read %d TUM poses from %s", len(poses), name)
    return values[:, 0].copy(), poses


# ---------------------------------------------------------------- writing


def _check_poses(poses: np.ndarray, where: str) -> np.ndarray:
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (4, 4):
        raise TrajectoryError(f"cannot write {where}: poses must have shape [N, 4, 4], got {list(p.shape)}")
    if p.shape[0] == 0:
        raise TrajectoryError(f"cannot write {where}: no poses")
    if not np.all(np.isfinite(p)):
        k = int(np.flatnonzero(~np.isfinite(p).all(axis=(1, 2)))[0])
        raise TrajectoryError(f"cannot write {where}: pose {k} contains NaN or inf")
    ortho, det = rotation_defect(p[:, :3, :3])
    bad = np.flatnonzero((ortho > ROTATION_TOL) | (det > ROTATION_TOL))
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(
            f"cannot write {where}: pose {k} has a 3x3 block that is not a rotation "
            f"(max|R^T R - I| = {ortho[k]:.3g})"
        )
    return p


def _format_rows(rows: np.ndarray) -> str:
    """Shortest round-trip ``repr`` of each float, space separated, one row a line."""
    return "".join(" ".join(repr(v) for v in row) + "\n" for row in rows.tolist())


def _write_text(dst: Source, text: str) -> None:
    if isinstance(dst, (str, os.PathLike)):
        path = check_output_path(dst, "trajectory file")
        with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    else:
        dst.write(text)


def _dst_name(dst: Source) -> str:
    if isinstance(dst, (str, os.PathLike)):
        return str(dst)
    return str(getattr(dst, "name", "<stream>"))


def write_kitti(dst: Source, poses: np.ndarray) -> None:
    """Write poses ``[N, 4, 4]`` as a KITTI file (atomic when ``dst`` is a path)."""
    p = _check_poses(poses, _dst_name(dst))
    _write_text(dst, _format_rows(p[:, :3, :].reshape(-1, 12)))


def write_tum(dst: Source, timestamps: np.ndarray, poses: np.ndarray) -> None:
    """Write ``timestamps [N]`` and poses ``[N, 4, 4]`` as ``t tx ty tz qx qy qz qw``."""
    where = _dst_name(dst)
    p = _check_poses(poses, where)
    t = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    if t.shape[0] != p.shape[0]:
        raise TrajectoryError(f"cannot write {where}: {t.shape[0]} timestamps for {p.shape[0]} poses")
    if not np.all(np.isfinite(t)):
        raise TrajectoryError(f"cannot write {where}: timestamps contain NaN or inf")
    rows = np.concatenate([t[:, None], p[:, :3, 3], quat_from_matrix(p[:, :3, :3])], axis=1)
    _write_text(dst, _format_rows(rows))


# ---------------------------------------------------------------- high level


def _check_format(format: str) -> str:
    if format not in FORMATS:
        raise TrajectoryError(f"unknown trajectory format {format!r}; use one of {', '.join(FORMATS)}")
    return format


def load_trajectory(path: str | os.PathLike[str], format: str = "kitti") -> Trajectory:
    """Read a trajectory file in ``format`` ("kitti" or "tum")."""
    if _check_format(format) == "kitti":
        return Trajectory(poses=read_kitti(path), timestamps=None, path=str(path))
    t, poses = read_tum(path)
    return Trajectory(poses=poses, timestamps=t, path=str(path))


def save_trajectory(
    path: Source,
    traj_or_poses: Trajectory | np.ndarray,
    format: str = "kitti",
    timestamps: np.ndarray | None = None,
) -> None:
    """Write a :class:`Trajectory` or poses ``[N, 4, 4]`` in ``format``.

    For TUM, timestamps come from ``timestamps``, else from the trajectory, else
    the frame indices ``0, 1, 2, ...`` are used.
    """
    _check_format(format)
    if isinstance(traj_or_poses, Trajectory):
        poses = traj_or_poses.poses
        if timestamps is None:
            timestamps = traj_or_poses.timestamps
    else:
        poses = traj_or_poses
    if format == "kitti":
        write_kitti(path, poses)
        return
    if timestamps is None:
        timestamps = np.arange(np.asarray(poses).shape[0], dtype=np.float64)
    write_tum(path, timestamps, poses)

