"""Frame preprocessing: grayscale, resize, CLAHE, and z-score normalisation.

The pipeline of the paper (section "Dataset"), applied to every frame:

1. decode as 8-bit grayscale (colour images are converted with OpenCV's
   luma weights);
2. resize to ``1200 x 360`` with ``cv2.INTER_AREA`` (KITTI frames are
   1241x376, 1226x370 or 1242x375, so this is a slight downscale, where area
   averaging avoids aliasing);
3. Contrast Limited Adaptive Histogram Equalisation (CLAHE) on an ``8 x 8``
   grid of tiles (OpenCV's ``tileGridSize``; each tile is 150x45 pixels at
   1200x360) with clip limit ``2.0`` (a tile's histogram bins are clipped at
   twice their mean height before equalisation);
4. the result is ``uint8 [360, 1200]``; the cache stores it as is.

The z-score normalisation (:func:`normalize`) is applied when frames are fed
to the network, with the mean and standard deviation of the training split's
CLAHE output (:class:`ImageStats`). Those statistics travel with a trained
model so that prediction on new data uses the training statistics.
"""

from __future__ import annotations

import logging
import os
import threading
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import DataError

logger = logging.getLogger(__name__)

__all__ = ["INTERPOLATIONS", "PreprocessSettings", "ImageStats", "load_gray", "to_gray", "preprocess", "normalize"]

#: Names accepted by :attr:`PreprocessSettings.interpolation`.
INTERPOLATIONS: dict[str, int] = {
    "area": cv2.INTER_AREA,
    "linear": cv2.INTER_LINEAR,
    "cubic": cv2.INTER_CUBIC,
    "nearest": cv2.INTER_NEAREST,
}


@dataclass(frozen=True)
class PreprocessSettings:
    """How a frame becomes a network input (see the module docstring).

    Attributes:
        width, height: output size in pixels (1200x360 in the paper).
        clahe_tiles: CLAHE tile grid is ``clahe_tiles x clahe_tiles``; 0 disables CLAHE.
        clahe_clip: CLAHE clip limit (relative to the mean histogram bin height).
        interpolation: resize method, one of :data:`INTERPOLATIONS`.
    """

    width: int = 1200
    height: int = 360
    clahe_tiles: int = 8
    clahe_clip: float = 2.0
    interpolation: str = "area"

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise DataError(f"preprocessing size must be positive, got {self.width}x{self.height}")
        if self.clahe_tiles < 0:
            raise DataError(f"clahe_tiles must be >= 0 (0 disables CLAHE), got {self.clahe_tiles}")
        if self.clahe_clip <= 0:
            raise DataError(f"clahe_clip must be > 0, got {self.clahe_clip}")
        if self.interpolation not in INTERPOLATIONS:
            raise DataError(
                f"unknown interpolation {self.interpolation!r}; choose one of {', '.join(INTERPOLATIONS)}"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """Output ``(height, width)``."""
        return (self.height, self.width)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PreprocessSettings":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataError(f"unknown preprocessing setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**data)


@dataclass
class ImageStats:
    """Mean and standard deviation of preprocessed pixel intensities (0..255 scale)."""

    mean: float
    std: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mean) and np.isfinite(self.std)) or self.std <= 0:
            raise DataError(f"image statistics need a finite mean and a positive std, got {self.mean}, {self.std}")

    def to_dict(self) -> dict[str, float]:
        return {"mean": float(self.mean), "std": float(self.std)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ImageStats":
        try:
            return cls(mean=float(data["mean"]), std=float(data["std"]))
        except (KeyError, TypeError, ValueError):
            raise DataError(f"image statistics need numbers 'mean' and 'std', got {data!r}") from None


def _truncated(data: np.ndarray) -> bool:
    """True if encoded image bytes end early (checked before decoding, so the
    decoder's own complaints on stderr are avoided): a PNG without its IEND
    chunk, a JPEG without its end-of-image marker, a WebP or BMP shorter than
    its header says, or an empty file."""
    head = data[:16].tobytes()
    if not head:
        return True
    tail = data[-1024:].tobytes()
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return b"IEND" not in tail
    if head.startswith(b"\xff\xd8"):
        return b"\xff\xd9" not in tail
    if head.startswith(b"RIFF") and head[8:12] == b"WEBP":
        return data.size < int.from_bytes(head[4:8], "little") + 8
    if head.startswith(b"BM") and len(head) >= 6:
        return data.size < int.from_bytes(head[2:6], "little")
    return False


def load_gray(path: str | os.PathLike[str]) -> np.ndarray:
    """Decode an image file as grayscale ``uint8 [H, W]``.

    Colour images are converted to gray; 16-bit images are scaled to 8 bits.
    Raises :class:`DataError` naming the file when it is missing or cannot be
    decoded.
    """
    p = Path(path)
    try:
        data = np.fromfile(p, dtype=np.uint8)
    except FileNotFoundError:
        raise DataError(f"frame {p} does not exist") from None
    except OSError as exc:
        raise DataError(f"cannot read frame {p}: {exc.strerror or exc}") from None
    img = None if _truncated(data) else cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise DataError(
            f"cannot decode frame {p} (corrupt, truncated or not an image); replace or remove it"
        )
    return img


_LOCAL = threading.local()
"""Per-thread CLAHE objects: an OpenCV CLAHE keeps scratch buffers and must not be shared
between threads (the cache builds frames in a thread pool)."""


def to_gray(frame: np.ndarray | str | os.PathLike[str], where: str = "") -> np.ndarray:
    """A frame as ``uint8 [H, W]``: a path is decoded (:func:`load_gray`); an array that is
    gray, BGR or BGRA is converted, float images in [0, 1] scaled to [0, 255]."""
    if isinstance(frame, (str, os.PathLike)):
        return load_gray(frame)
    arr = np.asarray(frame)
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        arr = cv2.cvtColor(arr, cv2.COLOR_BGR2GRAY if arr.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if arr.ndim != 2:
        label = f"frame {where} " if where else "a frame "
        raise DataError(f"{label}has shape {list(arr.shape)}; expected [H, W] or [H, W, 3]")
    if arr.dtype != np.uint8:
        if np.issubdtype(arr.dtype, np.floating) and arr.max(initial=0) <= 1.0:
            arr = arr * 255.0
        arr = np.clip(arr, 0, 255).astype(np.uint8)
    return arr


def _clahe(clip: float, tiles: int) -> Any:
    cache = getattr(_LOCAL, "clahe", None)
    if cache is None:
        cache = _LOCAL.clahe = {}
    key = (clip, tiles)
    if key not in cache:
        cache[key] = cv2.createCLAHE(clipLimit=clip, tileGridSize=(tiles, tiles))
    return cache[key]


def preprocess(gray: np.ndarray, settings: PreprocessSettings = PreprocessSettings()) -> np.ndarray:
    """Resize and equalise one grayscale frame: ``uint8 [H, W]`` (any size) -> ``uint8 [height, width]``."""
    if gray.ndim != 2 or gray.dtype != np.uint8:
        raise DataError(
            f"preprocess expects a 2-D uint8 grayscale image, got shape {list(gray.shape)} "
            f"and dtype {gray.dtype}; decode frames with load_gray"
        )
    out = gray
    if out.shape != settings.shape:
        out = cv2.resize(out, (settings.width, settings.height), interpolation=INTERPOLATIONS[settings.interpolation])
    if settings.clahe_tiles > 0:
        out = _clahe(settings.clahe_clip, settings.clahe_tiles).apply(out)
    return out


def normalize(frames: np.ndarray, stats: ImageStats, out: np.ndarray | None = None) -> np.ndarray:
    """Z-score ``(x - mean) / std``: ``uint8 [..., H, W]`` -> ``float32 [..., H, W]``.

    ``out``: a float32 array of the frames' shape to write into (no allocation).
    """
    if out is None:
        out = np.asarray(frames, dtype=np.float32) - np.float32(stats.mean)
    else:
        out[...] = frames
        out -= np.float32(stats.mean)
    out *= np.float32(1.0 / stats.std)
    return out
