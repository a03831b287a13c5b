"""Frame decoding, resize + CLAHE, settings and image statistics."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import KITTI, needs_kitti

from ramvo.data.preprocess import (
    ImageStats,
    PreprocessSettings,
    load_gray,
    normalize,
    preprocess,
)
from ramvo.errors import DataError

FRAME = KITTI / "sequences" / "00" / "image_0" / "000000.webp"


def _texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, (h, w), dtype=np.uint8), (7, 7), 0)


def test_load_gray_converts_colour(tmp_path: Path) -> None:
    bgr = np.zeros((10, 20, 3), np.uint8)
    bgr[..., 2] = 200  # pure red
    assert cv2.imwrite(str(tmp_path / "c.png"), bgr)
    gray = load_gray(tmp_path / "c.png")
    assert gray.shape == (10, 20) and gray.dtype == np.uint8
    assert abs(int(gray[0, 0]) - 0.299 * 200) <= 1.5  # luma weight of red


@pytest.mark.parametrize("ext", [".png", ".jpg", ".webp", ".bmp"])
def test_truncated_frame_is_an_error_naming_the_file(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"000000{ext}"
    assert cv2.imwrite(str(path), _texture(60, 80))
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DataError, match="cannot decode frame .*000000.* truncated") as exc:
        load_gray(path)
    assert str(path) in str(exc.value)


def test_not_an_image_and_missing(tmp_path: Path) -> None:
    (tmp_path / "x.png").write_text("not an image")
    with pytest.raises(DataError, match="cannot decode frame"):
        load_gray(tmp_path / "x.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(DataError, match="cannot decode frame"):
        load_gray(tmp_path / "empty.png")
    with pytest.raises(DataError, match="does not exist"):
        load_gray(tmp_path / "missing.png")


def test_preprocess_is_area_resize_then_clahe() -> None:
    gray = _texture(376, 1241)
    out = preprocess(gray)
    assert out.shape == (360, 1200) and out.dtype == np.uint8
    resized = cv2.resize(gray, (1200, 360), interpolation=cv2.INTER_AREA)
    expected = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(resized)
    np.testing.assert_array_equal(out, expected)
    assert not np.array_equal(out, resized)
    plain = preprocess(gray, PreprocessSettings(clahe_tiles=0))
    np.testing.assert_array_equal(plain, resized)


@needs_kitti
def test_real_frame() -> None:
    gray = load_gray(FRAME)
    assert gray.shape == (376, 1241) and gray.dtype == np.uint8
    out = preprocess(gray)
    assert out.shape == (360, 1200)
    # CLAHE spreads the histogram: more contrast than the plain resize.
    assert out.std() > cv2.resize(gray, (1200, 360), interpolation=cv2.INTER_AREA).std()


def test_preprocess_rejects_non_gray() -> None:
    with pytest.raises(DataError, match="2-D uint8"):
        preprocess(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(DataError, match="2-D uint8"):
        preprocess(np.zeros((10, 10), np.float32))


def test_settings_round_trip_and_validation() -> None:
    s = PreprocessSettings(width=600, height=180, clahe_clip=3.0, interpolation="linear")
    assert PreprocessSettings.from_dict(s.to_dict()) == s
    assert PreprocessSettings().to_dict() == {
        "width": 1200, "height": 360, "clahe_tiles": 8, "clahe_clip": 2.0, "interpolation": "area"
    }
    with pytest.raises(DataError, match="unknown preprocessing setting"):
        PreprocessSettings.from_dict({"widht": 3})
    with pytest.raises(DataError, match="unknown interpolation"):
        PreprocessSettings(interpolation="bogus")
    with pytest.raises(DataError, match="positive"):
        PreprocessSettings(width=0)


def test_normalize_z_scores() -> None:
    frames = np.array([[[0, 100], [200, 255]]], dtype=np.uint8)
    stats = ImageStats(mean=100.0, std=50.0)
    out = normalize(frames, stats)
    assert out.dtype == np.float32 and out.shape == frames.shape
    np.testing.assert_allclose(out, [[[-2.0, 0.0], [2.0, 3.1]]], rtol=1e-6)
    assert ImageStats.from_dict(stats.to_dict()) == stats
    with pytest.raises(DataError):
        ImageStats(mean=1.0, std=0.0)
    with pytest.raises(DataError):
        ImageStats.from_dict({"mean": 1.0})
