"""Read image sequences in the KITTI odometry layout, or plain image folders.

The KITTI odometry layout::

    ROOT/
      sequences/XX/image_0/000000.png   (or .jpg, .jpeg, .webp; mixed is fine)
      sequences/XX/calib.txt            required: a line "P0: <12 numbers>"
      sequences/XX/times.txt            optional: one timestamp (s) a line; 10 Hz if absent
      poses/XX.txt                      optional: ground truth, one KITTI pose a line

Frames are numbered from ``000000`` without gaps; the number of frames must
equal the number of lines of ``times.txt`` and of the pose file when those
exist. Every problem raises :class:`~ramvo.errors.DataError` naming the file
and the fix.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError, TrajectoryError
from ..trajectory import read_kitti
from .camera import parse_projection

logger = logging.getLogger(__name__)

__all__ = [
    "KITTI_EXTENSIONS",
    "FOLDER_EXTENSIONS",
    "DEFAULT_RATE_HZ",
    "KittiSequence",
    "read_sequence",
    "read_image_folder",
    "list_sequences",
    "read_p0",
    "read_times",
]

#: Image extensions accepted in ``image_0``.
KITTI_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".webp")
#: Image extensions accepted in a plain image folder.
FOLDER_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".webp", ".bmp")
#: Frame rate assumed when a sequence has no ``times.txt`` (KITTI records at 10 Hz).
DEFAULT_RATE_HZ = 10.0

_LAYOUT = (
    "expected the KITTI odometry layout ROOT/sequences/XX/image_0/000000.png "
    "with ROOT/sequences/XX/calib.txt (and optionally ROOT/poses/XX.txt)"
)


@dataclass
class KittiSequence:
    """One sequence of a KITTI-layout dataset.

    Attributes:
        name: sequence name, e.g. ``"00"``.
        root: the dataset root (the folder holding ``sequences/``).
        frames: ``N`` image paths, in frame order.
        P0: ``[3, 4]`` projection matrix of the left grayscale camera.
        times: ``[N]`` timestamps in seconds.
        poses: ``[N, 4, 4]`` camera-to-world ground truth, or None.
    """

    name: str
    root: Path
    frames: list[Path]
    P0: np.ndarray
    times: np.ndarray
    poses: np.ndarray | None

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def folder(self) -> Path:
        """``ROOT/sequences/<name>``."""
        return self.root / "sequences" / self.name

    @property
    def calib_path(self) -> Path:
        return self.folder / "calib.txt"

    @property
    def times_path(self) -> Path:
        return self.folder / "times.txt"

    @property
    def poses_path(self) -> Path:
        return self.root / "poses" / f"{self.name}.txt"


def _sequences_dir(root: Path) -> Path:
    if not root.exists():
        raise DataError(f"dataset folder {root} does not exist; check --data")
    if not root.is_dir():
        raise DataError(f"dataset path {root} is a file, not a folder; {_LAYOUT}")
    seq_dir = root / "sequences"
    if not seq_dir.is_dir():
        raise DataError(f"{root} has no 'sequences' folder; {_LAYOUT}")
    return seq_dir


def list_sequences(root: str | Path) -> list[str]:
    """Names of the sequences under ``ROOT/sequences`` (folders with ``image_0``), sorted."""
    seq_dir = _sequences_dir(Path(root))
    return sorted(p.name for p in seq_dir.iterdir() if (p / "image_0").is_dir())


def read_p0(path: Path) -> np.ndarray:
    """The ``P0`` line of a KITTI ``calib.txt`` as ``[3, 4]`` float64."""
    if not path.is_file():
        raise DataError(
            f"calibration file {path} is missing; each sequence needs calib.txt "
            "with a line 'P0: <12 numbers>' (the left camera's projection matrix)"
        )
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DataError(f"cannot read calibration file {path}: {exc.strerror or exc}") from None
    P0 = parse_projection(text, path)
    if P0 is None:
        raise DataError(f"{path} has no 'P0:' line; add the left camera's 3x4 projection matrix")
    return P0


def read_times(path: Path) -> np.ndarray:
    """Timestamps of a ``times.txt``: one number a line -> ``[N]`` float64."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DataError(f"cannot read {path}: {exc.strerror or exc}") from None
    values: list[float] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.strip().lstrip("\ufeff")
        if not line:
            continue
        try:
            values.append(float(line))
        except ValueError:
            raise DataError(
                f"{path}, line {lineno}: {line[:40]!r} is not a timestamp; "
                "times.txt holds one number (seconds) a line"
            ) from None
    return np.asarray(values, dtype=np.float64)


def _numbered_frames(image_dir: Path) -> list[Path]:
    """Frames of an ``image_0`` folder, checked to be numbered 0..N-1."""
    by_number: dict[int, Path] = {}
    for p in image_dir.iterdir():
        if p.suffix.lower() not in KITTI_EXTENSIONS or not p.is_file():
            continue
        if not p.stem.isdigit():
            raise DataError(
                f"frame {p} is not named by its number; KITTI frames are named 000000{p.suffix}, "
                "000001... (rename it or move it out of image_0)"
            )
        n = int(p.stem)
        if n in by_number:
            raise DataError(f"frame number {n} appears twice: {by_number[n].name} and {p.name} in {image_dir}")
        by_number[n] = p
    if not by_number:
        raise DataError(
            f"{image_dir} holds no frames ({', '.join(KITTI_EXTENSIONS)}); {_LAYOUT}"
        )
    count = len(by_number)
    if max(by_number) != count - 1:
        missing = next(i for i in range(count + 1) if i not in by_number)
        raise DataError(
            f"frame {missing:06d} is missing in {image_dir} (frames must be numbered from 000000 "
            f"without gaps; found {count} frames up to {max(by_number):06d})"
        )
    return [by_number[i] for i in range(count)]


def read_sequence(root: str | Path, name: str) -> KittiSequence:
    """Read sequence ``name`` of the KITTI-layout dataset at ``root``.

    Returns a :class:`KittiSequence`; no image is decoded. Raises
    :class:`DataError` for a missing folder or calibration, a gap in the frame
    numbering, or a frame count that differs from ``times.txt`` or the poses.
    """
    root = Path(root).expanduser().absolute()
    seq_dir = _sequences_dir(root)
    folder = seq_dir / name
    if not (folder / "image_0").is_dir():
        available = list_sequences(root)
        listing = ", ".join(available) if available else "none"
        raise DataError(f"sequence {name!r} not found in {seq_dir} (available: {listing})")
    frames = _numbered_frames(folder / "image_0")
    n = len(frames)
    P0 = read_p0(folder / "calib.txt")

    times_path = folder / "times.txt"
    if times_path.is_file():
        times = read_times(times_path)
        if times.shape[0] != n:
            raise DataError(
                f"sequence {name}: {n} frames in {folder / 'image_0'} but {times.shape[0]} timestamps "
                f"in {times_path}; they must match one to one"
            )
    else:
        logger.debug("%s has no times.txt; assuming %g Hz", folder, DEFAULT_RATE_HZ)
        times = np.arange(n, dtype=np.float64) / DEFAULT_RATE_HZ

    poses_path = root / "poses" / f"{name}.txt"
    poses: np.ndarray | None = None
    if poses_path.is_file():
        try:
            poses = read_kitti(poses_path)
        except TrajectoryError as exc:
            raise DataError(f"ground truth of sequence {name}: {exc}") from None
        if poses.shape[0] != n:
            raise DataError(
                f"sequence {name}: {n} frames in {folder / 'image_0'} but {poses.shape[0]} poses "
                f"in {poses_path}; they must match one to one"
            )
    return KittiSequence(name=name, root=root, frames=frames, P0=P0, times=times, poses=poses)


_DIGITS = re.compile(r"(\d+)")


def _natural_key(path: Path) -> tuple[object, ...]:
    parts = _DIGITS.split(path.name.lower())
    return tuple((0, int(p), "") if p.isdigit() else (1, 0, p) for p in parts)


def read_image_folder(folder: str | Path) -> list[Path]:
    """Images of a plain folder, sorted naturally by the numbers in their names.

    A KITTI sequence folder (one with an ``image_0`` subfolder) stands for its
    ``image_0``. ``frame2.png`` comes before ``frame10.png``. Accepts
    png/jpg/jpeg/webp/bmp; an empty folder, a link to a missing file and two
    frames that sort alike (``1.png`` and ``1.webp``) raise :class:`DataError`.
    """
    folder = Path(folder).expanduser()
    if not folder.exists():
        raise DataError(f"image folder {folder} does not exist")
    if not folder.is_dir():
        raise DataError(f"{folder} is not a folder; give the folder that holds the frames")
    if (folder / "image_0").is_dir():  # a KITTI sequence folder
        folder = folder / "image_0"
    entries = [p for p in folder.iterdir() if p.suffix.lower() in FOLDER_EXTENSIONS]
    broken = sorted(p.name for p in entries if p.is_symlink() and not p.exists())
    if broken:
        raise DataError(f"frame {folder / broken[0]} is a link to a file that does not exist; "
                        "restore the file or remove the link")
    images = [p for p in entries if p.is_file()]
    if not images:
        raise DataError(
            f"image folder {folder} holds no images ({', '.join(FOLDER_EXTENSIONS)}); "
            "put the frames there, named so that they sort in time order (e.g. 000000.png)"
        )
    images.sort(key=_natural_key)
    stems = [_natural_key(Path(p.stem)) for p in images]
    for (a, ka), (b, kb) in zip(zip(images, stems), zip(images[1:], stems[1:])):
        if ka == kb:
            raise DataError(f"frames {a.name} and {b.name} in {folder} have the same name and number, "
                            "so their order is ambiguous; keep one of them")
    return images
