"""Frame sources: an image folder or a video, checked before any model is loaded.

:func:`open_frames` turns what a user points at into a :class:`FrameSource` that knows,
before a single frame is decoded for the model, everything prediction needs to check:

- the frames (sorted image files, or a video OpenCV can open) and how many there are;
- the size of the first frame, and (for an image folder) that every frame has that size,
  read from the file headers;
- the calibration beside the frames (``calib.txt`` in the folder, or in the KITTI sequence
  folder above ``image_0``), used when the user gives none;
- the time stamps beside the frames (``times.txt``, the same places), or the rate a video
  announces.

Iterating a source yields the frames (paths for a folder, ``uint8 [H, W]`` gray arrays
for a video) and counts what it yielded in :attr:`FrameSource.decoded`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Union

import cv2
import numpy as np

from .data.camera import Camera, camera_from_projection, frame_rate
from .data.kitti import KittiSequence, read_image_folder, read_times
from .data.preprocess import load_gray
from .errors import DataError, PredictError

log = logging.getLogger(__name__)

Frame = Union[Path, np.ndarray]
"""What a source yields: an image path, or a decoded gray frame ``uint8 [H, W]``."""

__all__ = ["Frame", "FrameSource", "open_frames", "iter_video", "video_frame_count", "video_rate",
           "image_size", "sequence_camera", "frames_error"]


def image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file from its header (Pillow), decoding it only when
    the header cannot be read."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except Exception:  # noqa: BLE001 - any header problem: decode it, which names the file
        gray = load_gray(path)
        return int(gray.shape[1]), int(gray.shape[0])


def sequence_camera(seq: KittiSequence) -> Camera:
    """The camera of a KITTI-layout sequence: its ``P0`` at the size of its first frame."""
    return camera_from_projection(seq.P0, image_size(seq.frames[0]), f"sequence {seq.name}: P0")


def iter_video(path: str | os.PathLike[str]) -> Iterator[np.ndarray]:
    """Frames of a video file as grayscale arrays ``uint8 [H, W]`` (OpenCV)."""
    p = Path(path)
    if not p.is_file():
        raise PredictError(f"video {p} does not exist")
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise PredictError(f"cannot open video {p} (unsupported format or not a video)")
    try:
        first = True
        while True:
            ok, frame = cap.read()
            if not ok:
                if first:
                    raise PredictError(f"video {p} has no decodable frame")
                break
            first = False
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    finally:
        cap.release()


def video_frame_count(path: str | os.PathLike[str]) -> int | None:
    """The number of frames a video file announces, or None."""
    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    cap.release()
    return n or None


def video_rate(path: str | os.PathLike[str]) -> float | None:
    """The frame rate a video file announces (Hz), or None when it announces none."""
    cap = cv2.VideoCapture(str(path))
    fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    cap.release()
    return fps if 0.0 < fps < 1000.0 else None


def _check_video(path: Path) -> None:
    if path.is_dir():
        raise PredictError(f"video {path} is a folder; give a video file, or --images for a folder of frames")
    if not path.exists():
        raise PredictError(f"video {path} does not exist")
    if not path.is_file():
        raise PredictError(f"video {path} is not a regular file; give a video file")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise PredictError(f"cannot open video {path} (unsupported format or not a video)")
    finally:
        cap.release()


def _beside(folder: Path, name: str) -> Path | None:
    """``folder/name``, or ``folder/../name`` when ``folder`` is a KITTI ``image_0``."""
    for place in (folder, folder.parent) if folder.name == "image_0" else (folder,):
        if (place / name).is_file():
            return place / name
    return None


@dataclass
class FrameSource:
    """Frames to predict, with what is known of them before decoding (see the module docstring)."""

    kind: str
    """``"images"`` or ``"video"``."""
    path: Path
    """The image folder (its ``image_0`` for a KITTI sequence folder) or the video file."""
    size: tuple[int, int]
    """``(width, height)`` of the first frame."""
    files: list[Path] | None = None
    """The image files in time order (None for a video)."""
    total: int | None = None
    """The number of frames (a video's announced count, None when it announces none)."""
    fps: float | None = None
    """The frames' rate: a video's own, or that of ``times.txt`` beside the frames (None: unknown)."""
    times: np.ndarray | None = None
    """``[N]`` time stamps of ``times.txt`` beside the frames, one a frame (None: no such file)."""
    calib_path: Path | None = None
    """A ``calib.txt`` beside the frames (None: none found)."""
    decoded: int = field(default=0, init=False)
    """Frames yielded so far by iterating the source."""

    def __iter__(self) -> Iterator[Frame]:
        self.decoded = 0
        frames: Iterator[Frame] = iter(self.files) if self.files is not None else iter_video(self.path)
        for frame in frames:
            self.decoded += 1
            yield frame

    @property
    def short(self) -> bool:
        """Whether a video decoded fewer frames than it announced (after iterating)."""
        return self.kind == "video" and self.total is not None and 0 < self.decoded < self.total

    def check_sizes(self) -> None:
        """Refuse an image folder whose frames differ in size, reading only the headers."""
        if self.files is None:
            return
        for p in self.files[1:]:
            size = image_size(p)
            if size != self.size:
                raise PredictError(
                    f"frame {p} is {size[0]}x{size[1]} but the first frame {self.files[0].name} is "
                    f"{self.size[0]}x{self.size[1]}; all frames of a sequence must have one size"
                )


def open_frames(images: str | os.PathLike[str] | None = None, video: str | os.PathLike[str] | None = None,
                check_sizes: bool = True) -> FrameSource:
    """The :class:`FrameSource` of an image folder (``images``) or a video file (``video``),
    exactly one of them; :class:`~ramvo.errors.PredictError` or
    :class:`~ramvo.errors.DataError` with one clear line for anything that cannot be read."""
    if (images is None) == (video is None):
        raise PredictError("give exactly one frame source: an image folder or a video file")
    if images is not None:
        files = read_image_folder(Path(images))
        folder = files[0].parent
        if len(files) < 2:
            raise PredictError(f"image folder {images} holds {len(files)} frame; "
                               "at least 2 are needed to estimate motion")
        src = FrameSource("images", folder, image_size(files[0]), files=files, total=len(files),
                          calib_path=_beside(folder, "calib.txt"))
        times_path = _beside(folder, "times.txt")
        if times_path is not None:
            times = read_times(times_path)
            if times.shape[0] == len(files):
                src.times = times
                src.fps = frame_rate(times)
            else:
                log.warning("%s holds %d time stamps for %d frames; it is not used", times_path,
                            times.shape[0], len(files))
        if check_sizes:
            src.check_sizes()
        return src
    path = Path(video)  # type: ignore[arg-type]
    _check_video(path)
    decoded = iter_video(path)
    try:
        first = next(decoded)
    except StopIteration:  # pragma: no cover - iter_video raises for an empty video
        raise PredictError(f"video {path} has no decodable frame") from None
    finally:
        decoded.close()
    return FrameSource("video", path, (int(first.shape[1]), int(first.shape[0])),
                       total=video_frame_count(path), fps=video_rate(path))


def frames_error(source: FrameSource, exc: DataError | PredictError) -> PredictError:
    """A prediction error of ``source`` naming the video (its frames have no file names)."""
    if source.kind == "video":
        return PredictError(f"video {source.path}: {exc}")
    return PredictError(str(exc))
