"""The synthetic KITTI-layout generator: layout, determinism, trajectories, geometry, errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import KITTI, KITTI_POSES, needs_kitti, needs_poses, refused, run_cli

from ramvo.errors import RamvoError, SynthError, TrajectoryError
from ramvo.geometry import invert
from ramvo.synth import (
    KITTI_CAMERA,
    Camera,
    Renderer,
    car_trajectory,
    image_statistics,
    plan_sequence,
    sequence_renderer,
    synthesize,
)
from ramvo.synth.textures import make_textures
from ramvo.synth.world import CLEARANCE, WorldBuilder, path_clearance
from ramvo.trajectory import read_kitti, write_kitti

KITTI_IMAGES = KITTI / "sequences" / "00" / "image_0"
K = KITTI_CAMERA.K


def rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (deg) of ``Ra^T Rb``."""
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0))))


@pytest.fixture(scope="module")
def plan():
    """Sequence 00, seed 0: straight start, a turn from about frame 30."""
    return plan_sequence("00", 90, 0)


@pytest.fixture(scope="module")
def renderer(plan):
    return sequence_renderer(plan, 0)


# ------------------------------------------------------------------ layout and files


def test_layout_and_formats(tmp_path: Path) -> None:
    out = synthesize(tmp_path / "ds", ["00", "04"], 3, seed=0)
    assert out == [tmp_path / "ds" / "sequences" / "00", tmp_path / "ds" / "sequences" / "04"]
    for seq in ("00", "04"):
        d = tmp_path / "ds" / "sequences" / seq
        names = sorted(p.name for p in (d / "image_0").iterdir())
        assert names == ["000000.png", "000001.png", "000002.png"]
        img = cv2.imread(str(d / "image_0" / "000001.png"), cv2.IMREAD_UNCHANGED)
        assert img.shape == (376, 1241) and img.dtype == np.uint8
        assert img.std() > 20  # a picture, not a flat image
        calib = (d / "calib.txt").read_text().splitlines()
        p0 = calib[0].split()
        assert p0[0] == "P0:" and len(p0) == 13
        P0 = np.array(p0[1:], float).reshape(3, 4)
        np.testing.assert_allclose(P0[:, :3], K, atol=1e-9)
        assert (d / "times.txt").read_text() == "0.000000e+00\n1.000000e-01\n2.000000e-01\n"
        poses = read_kitti(tmp_path / "ds" / "poses" / f"{seq}.txt")
        assert poses.shape == (3, 4, 4)
        np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    a = read_kitti(tmp_path / "ds" / "poses" / "00.txt")
    b = read_kitti(tmp_path / "ds" / "poses" / "04.txt")
    assert not np.allclose(a[1:], b[1:])  # sequences get their own trajectories
    assert not list((tmp_path / "ds").rglob("*.tmp"))


def test_same_arguments_same_bytes_any_worker_count(tmp_path: Path) -> None:
    synthesize(tmp_path / "a", ["02"], 3, seed=0, workers=1)
    synthesize(tmp_path / "b", ["02"], 3, seed=0, workers=2)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == 3 + 3
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    assert not np.allclose(car_trajectory(50, 0, 2), car_trajectory(50, 1, 2))  # the seed matters


def test_rerun_cleans_interrupted_and_longer_runs(tmp_path: Path) -> None:
    synthesize(tmp_path, ["00"], 4, seed=0)
    images = tmp_path / "sequences" / "00" / "image_0"
    good = (images / "000001.png").read_bytes()
    (images / ".000002.png.abc.tmp").write_bytes(b"half")
    (images / "000001.png").write_bytes(b"truncated")
    synthesize(tmp_path, ["00"], 3, seed=0)
    assert sorted(p.name for p in images.iterdir()) == ["000000.png", "000001.png", "000002.png"]
    assert (images / "000001.png").read_bytes() == good
    assert len(read_kitti(tmp_path / "poses" / "00.txt")) == 3


# ------------------------------------------------------------------ trajectories and world


@pytest.mark.parametrize("seed,seq", [(0, 0), (1, 3), (7, 12)])
def test_car_trajectory_is_car_like(seed: int, seq: int) -> None:
    poses = car_trajectory(400, seed, seq)
    np.testing.assert_array_equal(poses[0], np.eye(4))
    rel = invert(poses[:-1]) @ poses[1:]
    step = np.linalg.norm(rel[:, :3, 3], axis=1)
    assert step.min() >= 0.3 - 1e-9 and step.max() <= 1.5 + 1e-9
    assert np.abs(np.diff(step)).max() < 0.1  # smooth speed
    yaw = np.degrees(np.arctan2(rel[:, 0, 2], rel[:, 2, 2]))
    assert np.abs(yaw).max() <= 3.05
    assert np.abs(yaw).max() > 1.0
    assert np.flatnonzero(np.abs(yaw) > 0.3)[0] < 30  # the first turn starts early
    assert np.abs(poses[:, 1, 3]).max() < 1e-9  # constant camera height
    fwd = poses[:, :3, 2]
    pitch = np.degrees(np.arcsin(np.clip(-fwd[:, 1], -1, 1)))
    assert np.abs(pitch).max() < 1.0
    np.testing.assert_allclose(car_trajectory(150, seed, seq), poses[:150])  # prefix-stable


def test_different_sequences_differ() -> None:
    a, b = car_trajectory(100, 0, 0), car_trajectory(100, 0, 1)
    assert np.abs(a[:, :3, 3] - b[:, :3, 3]).max() > 1.0


def test_world_does_not_depend_on_frame_count() -> None:
    short = plan_sequence("03", 20, 0)
    long = plan_sequence("03", 120, 0)
    np.testing.assert_array_equal(short.poses, long.poses[:20])
    np.testing.assert_array_equal(short.exposure, long.exposure[:20])
    big = {tuple(np.round(f.ravel(), 9)) for f in long.world.footprints}
    small = [tuple(np.round(f.ravel(), 9)) for f in short.world.footprints]
    assert len(small) > 20
    assert sum(f in big for f in small) == len(small)


def _assert_clear(plan, margin: float) -> None:
    path = plan.poses[:, :3, 3][:, [0, 2]]
    corners = plan.world.footprints.reshape(-1, 2)
    edges = (plan.world.footprints + np.roll(plan.world.footprints, -1, axis=1)) / 2
    pts = np.vstack([corners, edges.reshape(-1, 2)])
    assert path_clearance(path, pts).min() >= margin


def test_objects_keep_clear_of_the_path(plan) -> None:
    assert len(plan.world.footprints) > 30
    _assert_clear(plan, CLEARANCE - 0.01)  # the world resamples the path every 2.5 m


@needs_poses
def test_follow_kitti_poses(tmp_path: Path) -> None:
    src = read_kitti(KITTI_POSES / "07.txt")
    synthesize(tmp_path, ["07"], 3, poses_file=KITTI_POSES / "07.txt")
    got = read_kitti(tmp_path / "poses" / "07.txt")
    np.testing.assert_allclose(got, invert(src[0])[None] @ src[:3], atol=1e-8)
    np.testing.assert_array_equal(got[0], np.eye(4))
    plan = plan_sequence("07", 400, 0, src)
    _assert_clear(plan, CLEARANCE - 0.01)  # the world resamples the path every 2.5 m


# ------------------------------------------------------------------ geometry


def _feature_rotation_errors(plan, renderer: Renderer, pairs: list[int]) -> list[float]:
    """KLT + essential matrix between frames k and k + 1; error vs the true rotation (deg)."""
    errs = []
    for k in pairs:
        a = renderer.render(plan.poses[k], plan.exposure[k], tuple(plan.noise_offsets[k]))[0]
        b = renderer.render(plan.poses[k + 1], plan.exposure[k + 1], tuple(plan.noise_offsets[k + 1]))[0]
        rel = invert(plan.poses[k + 1]) @ plan.poses[k]  # camera k -> camera k + 1
        p0 = cv2.goodFeaturesToTrack(a, 2000, 0.01, 7)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, winSize=(21, 21), maxLevel=3)
        ok = st.ravel() == 1
        E, inl = cv2.findEssentialMat(p0[ok], p1[ok], K, cv2.USAC_ACCURATE, 0.999, 1.0)
        _, R, _, _ = cv2.recoverPose(E, p0[ok], p1[ok], K, mask=inl)
        errs.append(rotation_deg(R, rel[:3, :3]))
    return errs


def _turning_pairs(plan, n: int = 12) -> list[int]:
    rot = [rotation_deg(np.eye(3), (invert(plan.poses[k + 1]) @ plan.poses[k])[:3, :3]) for k in range(len(plan.poses) - 1)]
    pairs = sorted(np.argsort(rot)[-n:].tolist())
    assert np.median([rot[k] for k in pairs]) > 1.0  # the check is about real rotations
    return pairs


def test_essential_matrix_from_features_recovers_rotation(plan, renderer) -> None:
    pairs = _turning_pairs(plan)
    assert np.median(_feature_rotation_errors(plan, renderer, pairs)) < 0.05


@pytest.mark.parametrize(
    "camera",
    [
        Camera(fy=-KITTI_CAMERA.fy, cy=KITTI_CAMERA.height - 1 - KITTI_CAMERA.cy),  # flipped y
        Camera(cy=KITTI_CAMERA.cy + 20.0),
        Camera(fx=KITTI_CAMERA.fx * 1.03, fy=KITTI_CAMERA.fy * 1.03),
    ],
    ids=["flipped-y", "wrong-cy", "wrong-f"],
)
def test_essential_matrix_check_fails_on_a_wrong_projection(plan, camera) -> None:
    wrong = Renderer(plan.world, camera)
    pairs = _turning_pairs(plan)[::2]
    assert np.median(_feature_rotation_errors(plan, wrong, pairs)) > 0.05


def test_exact_correspondences_from_depth(plan, renderer) -> None:
    errs = []
    for k in range(0, 80, 8):
        _, depth = renderer.render(plan.poses[k])
        rel = invert(plan.poses[k + 1]) @ plan.poses[k]
        ys, xs = np.mgrid[4:376:10, 4:1241:10]
        d = depth[ys, xs]
        ok = np.isfinite(d) & (d < 150.0)
        xs, ys, d = xs[ok], ys[ok], d[ok].astype(np.float64)
        X = np.stack([(xs - K[0, 2]) / K[0, 0] * d, (ys - K[1, 2]) / K[1, 1] * d, d], axis=1)
        Y = X @ rel[:3, :3].T + rel[:3, 3]
        q = Y[:, :2] / Y[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
        p = np.stack([xs, ys], axis=1).astype(np.float64)
        E, inl = cv2.findEssentialMat(p, q, K, cv2.USAC_ACCURATE, 0.999, 0.1)
        _, R, _, _ = cv2.recoverPose(E, p, q, K, mask=inl)
        errs.append(rotation_deg(R, rel[:3, :3]))
    assert np.median(errs) < 0.001


def _marker_world():
    """A 1 m x 1 m sign 20 m ahead, 2 m right, 4 m up (above the horizon), facing the camera."""
    tiles = make_textures(0)
    b = WorldBuilder(tiles)
    centre = np.array([2.0, -4.0, 20.0])
    ex, ey = np.array([0.5, 0.0, 0.0]), np.array([0.0, -0.5, 0.0])
    quad = np.array([centre - ex - ey, centre + ex - ey, centre + ex + ey, centre - ex + ey])
    b.add_polygon(quad, np.array([[0, 0], [512, 0], [512, 512], [0, 512]]), b.tile("sign"), 1.0, two_sided=True, lit=False)
    world = b.build()
    return world, centre, quad


def _projection_error(camera: Camera) -> float:
    """Pixels between where KITTI's camera model puts the sign and where it is drawn."""
    world, centre, quad = _marker_world()
    pose = np.eye(4)
    pose[:3, :3] = cv2.Rodrigues(np.array([0.01, 0.05, -0.02]))[0]
    pose[:3, 3] = [0.3, 0.1, 2.0]
    r = Renderer(world, camera, noise=0.0, vignetting=0.0)
    _, depth = r.render(pose)
    drawn = depth < 100.0
    drawn[140:] = False  # the terrain background below the horizon
    if not drawn.any():
        return np.inf
    ys, xs = np.nonzero(drawn)
    Xc = (quad - pose[:3, 3]) @ pose[:3, :3]
    proj = Xc[:, :2] / Xc[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    box_err = max(
        abs(xs.min() - proj[:, 0].min()), abs(xs.max() - proj[:, 0].max()),
        abs(ys.min() - proj[:, 1].min()), abs(ys.max() - proj[:, 1].max()),
    )
    c = (centre - pose[:3, 3]) @ pose[:3, :3]
    u, v = c[:2] / c[2] * [K[0, 0], K[1, 1]] + K[:2, 2]
    depth_err = abs(float(depth[int(round(v)), int(round(u))]) - c[2])
    return float(box_err + 10.0 * depth_err)


def test_known_point_projects_where_drawn() -> None:
    assert _projection_error(KITTI_CAMERA) < 1.5


@pytest.mark.parametrize(
    "camera",
    [Camera(cx=KITTI_CAMERA.cx + 10.0), Camera(fy=-KITTI_CAMERA.fy, cy=KITTI_CAMERA.height - 1 - KITTI_CAMERA.cy)],
    ids=["wrong-cx", "flipped-y"],
)
def test_projection_check_fails_on_a_wrong_projection(camera: Camera) -> None:
    assert _projection_error(camera) > 5.0


# ------------------------------------------------------------------ realism


@needs_kitti
def test_contrast_and_texture_near_kitti(plan, renderer) -> None:
    kitti = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(KITTI_IMAGES.glob("*.webp"))[::60]]
    synth = [renderer.render(plan.poses[k], plan.exposure[k], tuple(plan.noise_offsets[k]))[0] for k in range(0, 90, 18)]
    for key in ("mean", "std", "gradient", "corners"):
        k = np.mean([image_statistics(im)[key] for im in kitti])
        s = np.mean([image_statistics(im)[key] for im in synth])
        assert 0.55 < s / k < 1.8, (key, s, k)


def _sobel_x(img: np.ndarray) -> float:
    return float(np.abs(cv2.Sobel(img.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3)).mean())


def _laplacian_std(img: np.ndarray) -> float:
    return float(cv2.Laplacian(img.astype(np.float32), cv2.CV_32F, ksize=1).std())


def test_a_small_camera_renders_what_a_kitti_frame_resized_down_shows(plan, renderer) -> None:
    """KITTI's camera at the demo's 300x90 renders like KITTI frames shrunk with INTER_AREA.

    Measured (4 frames of sequence 00, seed 0): mean absolute difference 5.4-6.9 grey levels
    (a half-pixel shift of the shrunk frame alone gives 5-6.5, a one-pixel shift 10-13), image
    std within 1 %, mean |Sobel x| within 4 %, Laplacian std 7-23 % higher (foliage cut-outs
    and polygon outlines are point-sampled, where the shrunk frame averages 17 samples), and
    noise std 0.45 against 0.44. With KITTI's per-pixel noise, blur and mip levels unscaled at
    300x90: difference 7.2-9.0, Sobel 9-17 % lower and Laplacian 17-30 % lower (a 0.5 px blur
    of coarse pixels), noise 3.4 times higher.
    """
    small_camera = KITTI_CAMERA.resized(300, 90)
    small = sequence_renderer(plan, 0, small_camera)

    def shrink(img: np.ndarray) -> np.ndarray:
        return cv2.resize(img, small_camera.size, interpolation=cv2.INTER_AREA)

    mad, std, sobel, lap = [], [], [], []
    for k in (0, 30, 60, 89):
        args = {"exposure": float(plan.exposure[k]), "noise_offset": tuple(int(o) for o in plan.noise_offsets[k])}
        direct = small.render(plan.poses[k], **args)[0]
        shrunk = shrink(renderer.render(plan.poses[k], **args)[0])
        assert direct.shape == shrunk.shape == (90, 300)
        mad.append(np.abs(direct.astype(np.float32) - shrunk).mean())
        std.append(direct.std() / shrunk.std())
        sobel.append(_sobel_x(direct) / _sobel_x(shrunk))
        lap.append(_laplacian_std(direct) / _laplacian_std(shrunk))
    assert np.mean(mad) < 7.0, mad
    assert 0.98 < np.mean(std) < 1.02, std
    assert 0.94 < np.mean(sobel) < 1.06, sobel
    assert 0.92 < np.mean(lap) < 1.32, lap

    def noise(render, size_down) -> float:  # two noise patterns of one view: only the noise differs
        a, b = (size_down(render(plan.poses[0], noise_offset=o)[0]).astype(np.float32) for o in ((0, 0), (37, 501)))
        return float((a - b).std() / np.sqrt(2.0))

    ratio = noise(small.render, lambda img: img) / noise(renderer.render, shrink)
    assert 0.9 < ratio < 1.15, ratio


def test_exposure_drifts_a_few_percent(plan) -> None:
    e = plan.exposure
    assert e[0] == pytest.approx(1.0, abs=0.01)
    assert 0.005 < e.std() and np.abs(e - 1.0).max() < 0.1


# ------------------------------------------------------------------ errors


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"sequences": ["0"]}, "two digits"),
        ({"sequences": ["001"]}, "two digits"),
        ({"sequences": ["ab"]}, "two digits"),
        ({"sequences": ["00", "00"]}, "more than once"),
        ({"sequences": []}, "no sequence"),
        ({"frames": 1}, "frames must be >= 2"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"workers": 0}, "workers must be >= 1"),
    ],
)
def test_bad_arguments(tmp_path: Path, kwargs: dict, match: str) -> None:
    args = {"out": tmp_path, "sequences": ["00"], "frames": 3}
    args.update(kwargs)
    with pytest.raises(SynthError, match=match):
        synthesize(**args)
    assert not (tmp_path / "sequences").exists()


def test_pose_file_errors(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryError):
        synthesize(tmp_path / "o", ["00"], 3, poses_file=tmp_path / "missing.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 0\n")
    with pytest.raises(TrajectoryError):
        synthesize(tmp_path / "o", ["00"], 3, poses_file=bad)
    short = tmp_path / "short.txt"
    write_kitti(short, car_trajectory(4))
    with pytest.raises(SynthError, match=r"has 4 poses, fewer than the 10 frames"):
        synthesize(tmp_path / "o", ["00"], 10, poses_file=short)


def test_unwritable_output(tmp_path: Path) -> None:
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(SynthError, match="not a folder"):
        synthesize(afile, ["00"], 2)
    with pytest.raises(SynthError):
        synthesize(afile / "sub", ["00"], 2)


def test_errors_are_ramvo_errors() -> None:
    assert issubclass(SynthError, RamvoError) and issubclass(TrajectoryError, RamvoError)


# ------------------------------------------------------------------ command line


def test_cli_writes_dataset(tmp_path: Path) -> None:
    r = run_cli("synth", "--out", tmp_path, "--sequences", "01", "--frames", "2", "--workers", "1", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "sequences" / "01" / "image_0" / "000001.png").is_file()
    assert "frames/s" in r.stdout


@pytest.mark.parametrize(
    "args,match",
    [
        (["--sequences", "7"], "bad sequence name '7'"),
        (["--frames", "1"], "frames must be >= 2"),
        (["--poses", "/nonexistent/poses.txt"], "poses.txt"),
    ],
)
def test_cli_errors_are_one_line(tmp_path: Path, args: list[str], match: str) -> None:
    r = run_cli("synth", "--out", str(tmp_path / "o"), "--no-progress", *args)
    refused(r, "synth", match)
