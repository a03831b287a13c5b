"""The user's camera and frame rate: calibration files, resampling into the model's camera,
the warning without a calibration, frame-rate subsampling, the camera in checkpoints, and
a clip of another camera that comes closer to the model's view (and, on real KITTI frames,
to the true motion) with its calibration than without."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from conftest import tiny_overrides

from ramvo.checkpoint import load_checkpoint, save_checkpoint, strip_checkpoint
from ramvo.configs import get_config
from ramvo.data.camera import (
    KITTI_CAMERA,
    Camera,
    Resampling,
    rate_step,
    read_camera,
    resample,
    training_camera,
)
from ramvo.data.preprocess import ImageStats, PreprocessSettings
from ramvo.data.targets import TargetStats
from ramvo.errors import CalibrationError, CheckpointError, PredictError
from ramvo.model.factory import build_model
from ramvo.predict import Odometry
from ramvo.synth import calib_text

SHARED = Path(__file__).resolve().parents[2] / "shared"
KITTI_07 = SHARED / "data" / "kitti" / "sequences" / "07"
#: a wide camera (93 deg across, KITTI's is 81) on a smaller sensor: the model's view is inside it
WIDE = Camera(640, 240, 300.0, 300.0, 330.0, 110.0)
#: a narrow camera (48 deg across): it sees the middle of the model's view
NARROW = Camera(900, 300, 1000.0, 1000.0, 460.0, 140.0)


def ramvo(*args: object, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "ramvo", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def one_line_file(cam: Camera, path: Path) -> Path:
    path.write_text(f"{cam.fx} {cam.fy} {cam.cx} {cam.cy}\n")
    return path


# ------------------------------------------------------------------ calibration files


def test_read_camera_kitti_and_one_line(tmp_path):
    kitti = tmp_path / "calib.txt"
    kitti.write_text(calib_text(WIDE))
    assert read_camera(kitti, WIDE.size) == WIDE
    line = tmp_path / "dpvo.txt"
    line.write_text("\ufeff# fx fy cx cy\n\n300 300.0 330 1.1e2\n", encoding="utf-8")
    assert read_camera(line, WIDE.size) == WIDE
    assert Camera.from_dict(WIDE.to_dict()) == WIDE
    kitti_07 = KITTI_07 / "calib.txt"
    if kitti_07.is_file():
        cam = read_camera(kitti_07, (1226, 370))
        assert (cam.fx, cam.cx, cam.cy) == (707.0912, 601.8873, 183.1104)


@pytest.mark.parametrize("text, words", [
    (None, "does not exist"),
    ("", "is empty"),
    ("# only a comment\n", "is empty"),
    ("1 2 3\n", "3 numbers where 'fx fy cx cy' needs 4"),
    ("300 300 330 110 0.1 0.01 0 0\n", "distortion coefficients"),
    ("fx=300 fy=300\n", "is not four numbers"),
    ("300 300 330 110\n1 2 3 4\n", "has 2 lines and no 'P0:' line"),
    ("P0: 1 0 0 0 0 1 0 0 0 0 1\n", "line 1: P0 needs 12 finite numbers, found 11"),
    ("-300 300 330 110\n", "focal lengths fx, fy must be positive"),
    ("300 300 1330 110\n", "principal point (1330, 110) lies outside the 640x240 frames"),
    ("P0: 300 0 330 0 0 300 110 0 0 0 2 0\n", "not a pinhole projection"),
])
def test_bad_calibration_files(tmp_path, text, words):
    path = tmp_path / "calib.txt"
    if text is not None:
        path.write_text(text)
    with pytest.raises(CalibrationError) as info:
        read_camera(path, WIDE.size)
    message = str(info.value)
    assert words in message and str(path) in message and "\n" not in message


# ------------------------------------------------------------------ resampling geometry


def _spot(cam: Camera, point: np.ndarray, sigma: float) -> np.ndarray:
    """A bright Gaussian spot where ``cam`` sees the 3-D point (camera frame)."""
    u, v = cam.fx * point[0] / point[2] + cam.cx, cam.fy * point[1] / point[2] + cam.cy
    y, x = np.mgrid[: cam.height, : cam.width]
    return np.round(255 * np.exp(-((x - u) ** 2 + (y - v) ** 2) / (2 * sigma**2))).astype(np.uint8)


def _centroid(img: np.ndarray) -> tuple[float, float]:
    w = np.where(img > 20, img.astype(np.float64), 0.0)
    y, x = np.mgrid[: img.shape[0], : img.shape[1]]
    return float((w * x).sum() / w.sum()), float((w * y).sum() / w.sum())


@pytest.mark.parametrize("src", [WIDE, NARROW, Camera(1920, 600, 1400.0, 1400.0, 950.0, 290.0)],
                         ids=["wide-upscaled", "narrow", "hd-downscaled"])
def test_a_ray_lands_where_the_model_camera_sees_it(src):
    point = np.array([3.0, -0.5, 20.0])
    out, mapping = resample(_spot(src, point, 4.0 * src.fx / 300.0), src, KITTI_CAMERA)
    assert out.shape == (KITTI_CAMERA.height, KITTI_CAMERA.width) and out.dtype == np.uint8
    u, v = _centroid(out)
    assert u == pytest.approx(KITTI_CAMERA.fx * 3.0 / 20.0 + KITTI_CAMERA.cx, abs=0.1)
    assert v == pytest.approx(KITTI_CAMERA.fy * -0.5 / 20.0 + KITTI_CAMERA.cy, abs=0.1)
    assert mapping.scale[0] == pytest.approx(KITTI_CAMERA.fx / src.fx)


@pytest.mark.parametrize("size", [(300, 90), (620, 188), (1241, 376)])
def test_a_resized_camera_sees_the_ray_where_the_resized_frame_shows_it(size):
    point = np.array([3.0, -0.5, 20.0])
    small = KITTI_CAMERA.resized(*size)
    assert small.size == size
    frame = cv2.resize(_spot(KITTI_CAMERA, point, 12.0), size, interpolation=cv2.INTER_AREA)
    u, v = _centroid(frame)
    assert u == pytest.approx(small.fx * point[0] / point[2] + small.cx, abs=0.05)
    assert v == pytest.approx(small.fy * point[1] / point[2] + small.cy, abs=0.05)
    back = small.resized(*KITTI_CAMERA.size)
    assert back.size == KITTI_CAMERA.size
    assert (back.fx, back.fy, back.cx, back.cy) == pytest.approx(
        (KITTI_CAMERA.fx, KITTI_CAMERA.fy, KITTI_CAMERA.cx, KITTI_CAMERA.cy), rel=1e-12)


@pytest.mark.parametrize("size", [(0, 90), (300, -1), (300.0, 90), (True, 90)])
def test_a_resized_camera_needs_positive_whole_sizes(size):
    with pytest.raises(CalibrationError, match="positive whole-number"):
        KITTI_CAMERA.resized(*size)


def test_a_crop_is_put_back_where_it_was_and_padding_is_reported():
    """Frames cropped out of KITTI frames (same focal length, principal point shifted) land
    pixel for pixel where they were; the rest of the model's view is padded and said so."""
    frame = np.random.default_rng(0).integers(0, 256, (KITTI_CAMERA.height, KITTI_CAMERA.width), np.uint8)
    x0, y0, w, h = 207, 62, 827, 251
    crop = Camera(w, h, KITTI_CAMERA.fx, KITTI_CAMERA.fy, KITTI_CAMERA.cx - x0, KITTI_CAMERA.cy - y0)
    out, mapping = resample(frame[y0 : y0 + h, x0 : x0 + w], crop, KITTI_CAMERA)
    np.testing.assert_array_equal(out[y0 : y0 + h, x0 : x0 + w], frame[y0 : y0 + h, x0 : x0 + w])
    assert mapping.padded == (x0, KITTI_CAMERA.width - x0 - w, y0, KITTI_CAMERA.height - y0 - h)
    assert mapping.cropped == (0, 0, 0, 0)
    text = mapping.describe()
    assert "nothing cropped" in text and "padded 207 left, 207 right, 62 top, 63 bottom px" in text
    # and the other way: the full frame into the crop's camera is cropped by as much
    back = Resampling(KITTI_CAMERA, crop)
    assert back.cropped == mapping.padded and back.padded == (0, 0, 0, 0)
    assert "cropped 207 left" in back.describe() and "no padding" in back.describe()
    np.testing.assert_array_equal(resample(frame, KITTI_CAMERA, KITTI_CAMERA)[0], frame)
    with pytest.raises(CalibrationError, match="does not fit the calibration of 827x251 frames"):
        mapping.apply(frame)


# ------------------------------------------------------------------ frame rate


@pytest.mark.parametrize("fps, k, warns", [
    (10, 1, False), (11.5, 1, False), (30, 3, False), (29.97, 3, False), (25, 3, False), (20, 2, False),
    (100, 10, False), (15, 1, True), (14, 1, True), (5, 1, True),
])
def test_rate_step(fps, k, warns):
    step, warning = rate_step(fps, 10.0)
    assert step == k and (warning is not None) == warns
    if warning:
        assert f"{fps:g} Hz" in warning and "10 Hz" in warning


# ------------------------------------------------------------------ Odometry and checkpoints


def _state(camera: Camera | None = KITTI_CAMERA, fps: float | None = 10.0) -> dict:
    """An untrained tiny model's checkpoint (320x96 inputs), enough to check the plumbing."""
    cfg = get_config("ppo-256", tiny_overrides())
    torch.manual_seed(0)
    state = {
        "config": cfg.to_dict(),
        "model": build_model(cfg).state_dict(),
        "image_stats": ImageStats(100.0, 50.0).to_dict(),
        "target_stats": TargetStats(np.zeros(6), np.ones(6)).to_dict(),
        "preprocess": PreprocessSettings(width=cfg.width, height=cfg.height).to_dict(),
    }
    if camera is not None:
        state["camera"] = camera.to_dict()
    if fps is not None:
        state["fps"] = fps
    return state


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory) -> Path:
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", _state(Camera(1241, 376, 700.0, 710.0,
                                                                                       600.0, 180.0), 12.5))


def test_checkpoint_camera_round_trip(tiny_ckpt, tmp_path):
    vo = Odometry.from_checkpoint(tiny_ckpt)
    assert vo.model_camera == Camera(1241, 376, 700.0, 710.0, 600.0, 180.0) and vo.model_fps == 12.5
    assert not vo.camera_assumed
    slim = strip_checkpoint(tiny_ckpt, tmp_path / "slim.pt")
    state = load_checkpoint(slim)
    assert state["camera"]["fx"] == 700.0 and state["fps"] == 12.5
    old = save_checkpoint(tmp_path / "old.pt", _state(None, None))
    vo = Odometry.from_checkpoint(old)
    assert vo.camera_assumed and vo.model_camera == KITTI_CAMERA and vo.model_fps == 10.0
    assert "assumed" in vo.model_camera_text()
    bad = save_checkpoint(tmp_path / "bad.pt", dict(_state(), camera={"fx": "wide"}))
    with pytest.raises(CheckpointError, match="camera needs exactly the fields"):
        Odometry.from_checkpoint(bad)


def test_training_camera_stores_the_first_and_warns_about_others(caplog):
    def seq(name: str, fx: float, dt: float = 0.1) -> SimpleNamespace:
        P0 = np.array([[fx, 0, 607.1928, 0], [0, fx, 185.2157, 0], [0, 0, 1, 0]])
        return SimpleNamespace(name=name, P0=P0, times=np.arange(5) * dt, source_size=(1241, 376))

    cam, fps = training_camera([seq("00", 718.856), seq("02", 718.856)])
    assert cam == KITTI_CAMERA and fps == pytest.approx(10.0) and not caplog.records
    cam, fps = training_camera([seq("00", 718.856), seq("04", 707.0912, 0.05)])
    assert cam == KITTI_CAMERA and fps == pytest.approx(10.0)
    messages = " ".join(r.getMessage() for r in caplog.records)
    assert "sequence 04 has another camera" in messages and "04 runs at 20 Hz" in messages


def _frames(cam: Camera, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [rng.integers(0, 256, (cam.height, cam.width), np.uint8) for _ in range(n)]


def test_predict_warns_without_calibration_only_for_another_size(tiny_ckpt):
    vo = Odometry.from_checkpoint(tiny_ckpt)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vo.predict(_frames(Camera(1242, 375), 3))  # KITTI 03's size: the same view
    with pytest.warns(UserWarning, match=r"frames are 640x240 .*--calib FILE"):
        vo.predict(_frames(WIDE, 3))
    vo.camera = WIDE
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pred = vo.predict(_frames(WIDE, 3))
    assert pred.poses.shape == (3, 4, 4)
    with pytest.raises(PredictError, match="1241x376 but the calibration is for 640x240 frames"):
        vo.predict(_frames(KITTI_CAMERA, 3))


def test_predict_keeps_one_frame_in_k(tiny_ckpt):
    vo = Odometry.from_checkpoint(tiny_ckpt)  # trained at 12.5 Hz
    frames = _frames(KITTI_CAMERA, 8)
    pred = vo.predict(frames, fps=37.5)
    np.testing.assert_array_equal(pred.indices, [0, 3, 6])
    direct = vo.predict(frames[::3])
    np.testing.assert_allclose(pred.poses, direct.poses, atol=1e-9)
    np.testing.assert_array_equal(vo.predict(frames, fps=12).indices, np.arange(8))
    with pytest.warns(UserWarning, match="frames at 18 Hz are far from the model's 12.5 Hz"):
        assert len(vo.predict(frames, fps=18).poses) == 8
    with pytest.raises(PredictError, match="frame rate must be a positive"):
        vo.predict(frames, fps=0.0)


# ------------------------------------------------------------------ another camera, end to end


@pytest.fixture(scope="module")
def clips(tiny_data, tmp_path_factory) -> dict[str, Path]:
    """The first 3 frames of the tiny set's sequence 02, rendered again through the wide
    camera by ``ramvo synth --calib``: the world and poses depend on the seed and sequence
    only, so the frames show the same scene as the tiny set's, through another lens."""
    root = tmp_path_factory.mktemp("cameras")
    calib = one_line_file(WIDE, root / "wide.txt")
    proc = ramvo("synth", "--out", root / "wide", "--sequences", "02", "--frames", 3, "--seed", 3,
                 "--calib", calib, "--size", f"{WIDE.width}x{WIDE.height}", "--workers", 1, "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return {"kitti": tiny_data, "wide": root / "wide", "wide-calib": calib}


def _gray(root: Path, k: int) -> np.ndarray:
    return cv2.imread(str(root / "sequences" / "02" / "image_0" / f"{k:06d}.png"), cv2.IMREAD_GRAYSCALE)


def test_another_camera_resampled_looks_like_the_model_camera(clips):
    """The same pose through camera B (wide), resampled with B's calibration into the model's
    camera A, is much closer to A's own frame than B's frame resized to A's size (which is
    what prediction without --calib does)."""
    assert read_camera(clips["wide"] / "sequences" / "02" / "calib.txt", WIDE.size) == WIDE
    for k in range(3):
        a, b = _gray(clips["kitti"], k), _gray(clips["wide"], k)
        assert b.shape == (WIDE.height, WIDE.width)
        calibrated, mapping = resample(b, WIDE, KITTI_CAMERA)
        resized = cv2.resize(b, KITTI_CAMERA.size, interpolation=cv2.INTER_AREA)
        left, right, top, bottom = mapping.padded
        valid = (slice(top, KITTI_CAMERA.height - bottom), slice(left, KITTI_CAMERA.width - right))
        mad = {n: float(np.abs(x[valid].astype(np.float64) - a[valid]).mean()) for n, x in
               (("calibrated", calibrated), ("resized", resized))}
        corr = {n: float(np.corrcoef(x[valid].ravel(), a[valid].ravel())[0, 1]) for n, x in
                (("calibrated", calibrated), ("resized", resized))}
        print(f"frame {k}: mean abs difference {mad['calibrated']:.1f} resampled, {mad['resized']:.1f} resized; "
              f"correlation {corr['calibrated']:.3f} and {corr['resized']:.3f}")
        assert mad["calibrated"] < 12 and corr["calibrated"] > 0.93, (mad, corr)
        assert mad["resized"] > 3 * mad["calibrated"] and corr["resized"] < corr["calibrated"] - 0.3, (mad, corr)


def test_cli_predict_without_calib_warns_once(clips, tiny_ckpt, tmp_path):
    """A plain folder of frames of another size, no calib.txt beside them: one warning naming --calib."""
    images = tmp_path / "frames"
    shutil.copytree(clips["wide"] / "sequences" / "02" / "image_0", images)
    plain = ramvo("predict", "--checkpoint", tiny_ckpt, "--images", images, "--out", tmp_path / "a.txt",
                  "--no-progress")
    assert plain.returncode == 0, plain.stderr
    warning = [line for line in plain.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and warning[0].startswith("ramvo predict: warning: frames are 640x240")
    assert "--calib FILE" in warning[0]


def test_cli_predict_reads_the_calib_txt_beside_the_frames(clips, tiny_ckpt, tmp_path):
    """A KITTI sequence folder: its calib.txt is the frames' camera (said once), no warning, and
    the same poses as with --calib naming that file."""
    images = clips["wide"] / "sequences" / "02"
    beside = ramvo("predict", "--checkpoint", tiny_ckpt, "--images", images, "--out", tmp_path / "a.txt",
                   "--no-progress")
    assert beside.returncode == 0, beside.stderr
    assert "warning" not in beside.stderr
    assert f"calibration {images / 'calib.txt'} (beside the frames)" in beside.stderr
    from ramvo.pipeline import PredictOptions, run_predict

    given = run_predict(PredictOptions(checkpoint=str(tiny_ckpt), images=str(images), out=str(tmp_path / "b.txt"),
                                       calib=str(images / "calib.txt"), engine="torch", progress=False))
    assert given.notes[0].endswith(f"(--calib): {WIDE.describe()}")
    assert (tmp_path / "a.txt").read_text() == (tmp_path / "b.txt").read_text()


def test_cli_predict_with_calib_says_what_it_crops(clips, tiny_ckpt, tmp_path):
    images = clips["wide"] / "sequences" / "02"
    calibrated = ramvo("predict", "--checkpoint", tiny_ckpt, "--images", images, "--out", tmp_path / "b.txt",
                       "--calib", clips["wide-calib"], "--no-progress")
    assert calibrated.returncode == 0, calibrated.stderr
    assert "warning" not in calibrated.stderr
    assert "scaled x2.333 wide, x2.367 high" in calibrated.stderr
    assert "cropped 73 left, 35 right, 34 top, 47 bottom px of each frame" in calibrated.stderr
    assert "3 poses written" in calibrated.stdout


def test_cli_predict_fps_keeps_one_frame_in_k(clips, tiny_ckpt, tmp_path):
    proc = ramvo("predict", "--checkpoint", tiny_ckpt, "--images", clips["kitti"] / "sequences" / "02",
                 "--out", tmp_path / "t.txt", "--fps", 37.5, "--format", "tum", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "frames at 37.5 Hz, the model's rate is 12.5 Hz: 1 frame in 3 kept (12.5 Hz)" in proc.stderr
    assert "4 poses written" in proc.stdout and "(1 frame in 3 kept: pose i is frame 3i)" in proc.stdout
    stamps = [float(line.split()[0]) for line in (tmp_path / "t.txt").read_text().splitlines()]
    assert stamps == pytest.approx([0.0, 0.08, 0.16, 0.24])  # frames 0, 3, 6, 9 at 37.5 Hz


@pytest.mark.parametrize("case, words", [
    ("missing", "does not exist"),
    ("three-numbers", "3 numbers where 'fx fy cx cy' needs 4"),
    ("outside", "principal point (900, 110) lies outside the 640x240 frames"),
    ("fps", "--fps must be a positive number"),
])
def test_cli_predict_bad_calibration_is_one_line_before_the_model_loads(clips, tmp_path, case, words):
    calib = tmp_path / "calib.txt"
    if case == "three-numbers":
        calib.write_text("300 300 330\n")
    elif case == "outside":
        calib.write_text("300 300 900 110\n")
    extra = ["--fps", "-1"] if case == "fps" else ["--calib", calib]
    # a checkpoint that does not exist: the calibration is read first
    proc = ramvo("predict", "--checkpoint", tmp_path / "never-read.pt", "--images", clips["wide"] / "sequences" / "02",
                 "--out", tmp_path / "t.txt", *extra)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ramvo predict: error: ") and words in lines[0], proc.stderr
    if case != "fps":
        assert str(calib) in lines[0]
    assert not (tmp_path / "t.txt").exists()


@pytest.mark.parametrize("args, words", [
    (["--size", "640x240"], "--size is the frame size of a --calib camera"),
    (["--calib", "CALIB", "--size", "640-240"], "--size '640-240': give the frame size as WIDTHxHEIGHT"),
    (["--calib", "CALIB", "--size", "100x100"], "lies outside the 100x100 frames"),
])
def test_cli_synth_bad_calibration(tmp_path, args, words):
    calib = one_line_file(WIDE, tmp_path / "wide.txt")
    proc = ramvo("synth", "--out", tmp_path / "o", "--frames", 2, *[str(calib) if a == "CALIB" else a for a in args])
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and lines[0].startswith("ramvo synth: error: ")
    assert words in lines[0], lines[0]
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ real KITTI, bundled weights


@pytest.mark.slow
@pytest.mark.skipif(not (KITTI_07 / "image_0").is_dir(), reason="shared KITTI 07 frames not available")
def test_kitti_07_cropped_predicts_better_with_its_calibration():
    """KITTI 07's frames cropped to their central 2/3 (a camera with a narrower view, principal
    point shifted): with the crop's calibration the bundled model's rotations are much closer
    to the truth than with the crop only resized, and near those it reads from the whole
    frames (40 frames here; the figures on all 160: docs/reference.md, your own camera)."""
    from ramvo.data.kitti import read_sequence
    from ramvo.metrics import evaluate

    seq = read_sequence(KITTI_07.parents[1], "07")
    n = 40
    frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in seq.frames[:n]]
    height, width = frames[0].shape
    full = read_camera(KITTI_07 / "calib.txt", (width, height))
    w, h = round(width * 2 / 3), round(height * 2 / 3)
    x0, y0 = (width - w) // 2, (height - h) // 2
    crops = [f[y0 : y0 + h, x0 : x0 + w] for f in frames]
    crop = Camera(w, h, full.fx, full.fy, full.cx - x0, full.cy - y0)
    vo = Odometry.from_pretrained("kitti-subset")
    with pytest.warns(UserWarning, match="--calib"):
        without = evaluate(seq.poses[:n], vo.predict(crops).poses)
    vo.camera = crop
    with_calib = evaluate(seq.poses[:n], vo.predict(crops).poses)
    print(f"cropped 07, {n} frames: ATE {with_calib.ate.rmse:.3f} m, RPE {with_calib.rpe.trans_rmse:.4f} m / "
          f"{with_calib.rpe.rot_rmse:.4f} deg with --calib; ATE {without.ate.rmse:.3f} m, RPE "
          f"{without.rpe.trans_rmse:.4f} m / {without.rpe.rot_rmse:.4f} deg without")
    vo.camera = full
    whole = evaluate(seq.poses[:n], vo.predict(frames).poses)
    print(f"whole frames: RPE {whole.rpe.trans_rmse:.4f} m / {whole.rpe.rot_rmse:.4f} deg")
    assert with_calib.rpe.rot_rmse < 0.8 * without.rpe.rot_rmse
    assert with_calib.rpe.rot_rmse < 1.5 * whole.rpe.rot_rmse
