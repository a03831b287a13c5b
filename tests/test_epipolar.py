"""The epipolar engine: rotation and direction from the essential matrix, step length from RAM-VO."""

from __future__ import annotations

import numpy as np
import pytest

from ramvo.baselines.classical import MotionEstimate
from ramvo.data.camera import Camera
from ramvo.data.kitti import read_sequence
from ramvo.epipolar import EpipolarOdometry, EpipolarSettings, join_motion, smooth_steps
from ramvo.errors import PredictError
from ramvo.geometry import relative_poses, vector_to_pose
from ramvo.metrics import evaluate
from ramvo.predict import Odometry


def test_join_motion_takes_the_geometry_and_the_learned_length():
    learned = vector_to_pose(np.array([0.01, 0.02, 0.03, 0.1, 0.0, 0.8]))
    R = vector_to_pose(np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]))[:3, :3]
    ok = MotionEstimate(R, np.array([0.0, 0.0, 1.0]), 100, 90)
    rel, used = join_motion(learned, ok, 2.5)
    assert used and np.allclose(rel[:3, :3], R) and np.allclose(rel[:3, 3], [0, 0, 2.5])
    failed = MotionEstimate(None, None, 3, 0, "tracks")
    rel, used = join_motion(learned, failed, 2.5)
    assert not used and np.allclose(rel[:3, :3], learned[:3, :3])
    assert np.isclose(np.linalg.norm(rel[:3, 3]), 2.5)
    assert np.allclose(rel[:3, 3] / 2.5, learned[:3, 3] / np.linalg.norm(learned[:3, 3]))


def test_smooth_steps_is_a_causal_exponential_filter():
    out = smooth_steps(np.array([1.0, 2.0, 2.0, 0.0]), 0.5)
    assert np.allclose(out, [1.0, 1.5, 1.75, 0.875])
    assert np.allclose(smooth_steps(np.array([3.0, 1.0]), 1.0), [3.0, 1.0])
    with pytest.raises(PredictError, match="smooth_alpha"):
        EpipolarSettings(smooth_alpha=0.0)
    with pytest.raises(PredictError, match="unknown scale"):
        EpipolarSettings(scale="gps")


@pytest.fixture(scope="module")
def drive(tiny_data):
    return read_sequence(tiny_data, "02")


def _camera(seq) -> Camera:
    from ramvo.data.camera import camera_from_projection
    from ramvo.sources import image_size

    return camera_from_projection(seq.P0, image_size(seq.frames[0]), "P0")


def test_rotation_from_geometry_length_from_the_model(tiny_run, drive):
    """On a rendered drive (known camera, known motion) the joined engine's rotations are close
    to the truth where the barely trained model's are not, and every step has exactly the
    model's length."""
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    learned = vo.predict(drive.frames)
    joined = EpipolarOdometry(vo, _camera(drive)).predict(drive.frames)
    assert joined.geometric.sum() >= len(drive.frames) - 3
    assert np.allclose(joined.steps, np.linalg.norm(vector_to_pose(learned.relative)[:, :3, 3], axis=1))
    assert np.allclose(np.linalg.norm(relative_poses(joined.poses)[:, :3, 3], axis=1), joined.steps)
    assert np.allclose(joined.learned, learned.relative)
    rot_joined = evaluate(drive.poses, joined.poses).rpe.rot_rmse
    rot_learned = evaluate(drive.poses, learned.poses).rpe.rot_rmse
    assert rot_joined < 0.25 * rot_learned and rot_joined < 0.1  # degrees


def test_streaming_equals_the_whole_sequence(tiny_run, drive):
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    engine = EpipolarOdometry(vo, _camera(drive), EpipolarSettings(scale="smooth"))
    whole = engine.predict(drive.frames[:6])
    engine.reset()
    streamed = [engine.step(f) for f in drive.frames[:6]]
    assert np.allclose(np.stack(streamed), whole.poses, atol=1e-6)


def test_ground_scale_takes_the_road_plane_and_falls_back_to_the_model(tiny_run, drive):
    """Scale "ground": a step from the road plane where one is found (the rendered road lies
    1.65 m below the camera), RAM-VO's step on the other pairs; streaming gives the same poses."""
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    engine = EpipolarOdometry(vo, _camera(drive), EpipolarSettings(scale="ground"))
    whole = engine.predict(drive.frames)
    learned = np.linalg.norm(vector_to_pose(whole.learned)[:, :3, 3], axis=1)
    truth = np.linalg.norm(relative_poses(drive.poses)[:, :3, 3], axis=1)
    assert whole.ground.sum() >= len(drive.frames) - 3
    assert np.allclose(whole.steps[~whole.ground], learned[~whole.ground])
    assert sum(whole.ground_reasons.values()) == int((~whole.ground).sum())
    ratio = whole.steps[whole.ground] / truth[whole.ground]
    assert np.all(np.abs(ratio - 1) < 0.25) and abs(np.median(ratio) - 1) < 0.15
    off = np.median(np.abs(ratio - 1))
    assert off < np.median(np.abs(learned[whole.ground] / truth[whole.ground] - 1))  # nearer than the model's
    engine.reset()
    streamed = [engine.step(f) for f in drive.frames]
    assert np.allclose(np.stack(streamed), whole.poses, atol=1e-6)


def test_frames_of_another_size_than_the_calibration_are_refused(tiny_run, drive):
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    engine = EpipolarOdometry(vo, Camera(640, 240, 300.0, 300.0, 320.0, 120.0))
    with pytest.raises(PredictError, match="calibration is for 640x240 frames"):
        engine.predict(drive.frames[:3])


def test_cli_epipolar_needs_the_frames_intrinsics(tiny_run, tiny_data, tmp_path):
    """Without a calibration, frames of the model's camera size use that camera (said); frames of
    another size are refused with one line naming --calib, before anything is written."""
    import shutil

    import cv2
    from conftest import refused, run_cli, run_here

    ckpt = tiny_run / "checkpoints" / "last.pt"
    plain = tmp_path / "plain"
    shutil.copytree(tiny_data / "sequences" / "02" / "image_0", plain)
    proc = run_cli("predict", "--checkpoint", ckpt, "--images", plain, "--out", tmp_path / "t.txt",
                   "--geometry", "epipolar", "--pairs-out", tmp_path / "pairs.csv", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "the epipolar engine uses" in proc.stderr and "epipolar geometry on" in proc.stderr
    rows = (tmp_path / "pairs.csv").read_text().splitlines()
    assert rows[0] == "pair,geometric,tracks,inliers,step_m" and len(rows) == 12  # 11 pairs
    small = tmp_path / "small"
    small.mkdir()
    for p in sorted(plain.glob("*.png"))[:3]:
        cv2.imwrite(str(small / p.name), cv2.resize(cv2.imread(str(p)), (640, 200)))
    proc = run_here("predict", "--checkpoint", ckpt, "--images", small, "--out", tmp_path / "s.txt",
                    "--geometry", "epipolar", "--no-progress")
    assert "--calib" in refused(proc, "predict", str(small))
    assert not (tmp_path / "s.txt").exists()
    proc = run_here("predict", "--checkpoint", ckpt, "--images", plain, "--out", tmp_path / "u.txt",
                    "--pairs-out", tmp_path / "p2.csv", "--no-progress")
    assert "--geometry epipolar" in refused(proc, "predict")
    proc = run_here("predict", "--checkpoint", ckpt, "--images", plain, "--out", tmp_path / "x.txt",
                    "--camera-height", "1.4", "--no-progress")
    assert "--scale ground" in refused(proc, "predict")
    from ramvo.pipeline import PredictOptions, run_predict

    summary = run_predict(PredictOptions(checkpoint=str(ckpt), images=str(plain), out=str(tmp_path / "g.txt"),
                                         geometry="epipolar", scale="ground", camera_height=1.65,
                                         pairs_out=str(tmp_path / "g.csv"), progress=False))
    assert any("from the road plane 1.65 m below the camera" in n for n in summary.notes)
    rows = (tmp_path / "g.csv").read_text().splitlines()
    assert rows[0] == "pair,geometric,tracks,inliers,step_m,ground" and len(rows) == 12
    for flags, needs in (({"scale": "ground"}, "--geometry epipolar"),
                         ({"geometry": "epipolar", "scale": "ground", "camera_height": -1.0}, "positive")):
        with pytest.raises(PredictError, match=needs):
            run_predict(PredictOptions(checkpoint=str(ckpt), images=str(plain), out=str(tmp_path / "x.txt"),
                                       progress=False, **flags))
    assert not (tmp_path / "x.txt").exists()
