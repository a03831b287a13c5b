"""Relative-motion targets: round trip through the ground truth, statistics."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import KITTI_POSES, needs_poses

from ramvo.data.targets import TargetStats, integrate_targets, relative_targets
from ramvo.errors import DataError
from ramvo.geometry import invert, vector_to_pose

GT00 = KITTI_POSES / "00.txt"


def _nearest_rotations(poses: np.ndarray) -> np.ndarray:
    """Replace each rotation block by the nearest rotation matrix (SVD)."""
    u, _, vt = np.linalg.svd(poses[:, :3, :3])
    out = poses.copy()
    out[:, :3, :3] = u @ vt
    return out


@needs_poses
def test_ground_truth_round_trip() -> None:
    from ramvo.trajectory import read_kitti

    gt = read_kitti(GT00)  # 4541 poses, 3.7 km
    vectors = relative_targets(gt)
    assert vectors.shape == (gt.shape[0] - 1, 6)
    # The file's rotation blocks carry 7 digits, so they are orthonormal only to ~2e-7;
    # Euler angles describe the nearest rotation. On that (exact) trajectory the round
    # trip is exact to rounding:
    exact = _nearest_rotations(gt)
    back = integrate_targets(relative_targets(exact))
    assert back.shape == gt.shape
    np.testing.assert_allclose(back, invert(exact[0]) @ exact, rtol=0, atol=1e-9)
    # and against the file as written it is as close as its 7 digits allow.
    np.testing.assert_allclose(integrate_targets(vectors), invert(gt[0]) @ gt, rtol=0, atol=1e-4)


@needs_poses
def test_targets_are_small_forward_motions() -> None:
    from ramvo.trajectory import read_kitti

    v = relative_targets(read_kitti(GT00)[:300])
    # roll, pitch, yaw within a few degrees a frame; z (forward) dominates
    assert np.abs(v[:, :3]).max() < 0.1
    assert np.all(np.abs(v[:, 5]) >= np.abs(v[:, 3]))
    assert 0.5 < v[:, 5].mean() < 1.5


def test_known_motion() -> None:
    step = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 1.0])
    poses = integrate_targets(np.tile(step, (5, 1)))
    np.testing.assert_allclose(poses[0], np.eye(4))
    np.testing.assert_allclose(relative_targets(poses), np.tile(step, (5, 1)), atol=1e-12)
    start = vector_to_pose(np.array([0.1, 0.2, 0.3, 4.0, 5.0, 6.0]))
    np.testing.assert_allclose(relative_targets(start @ poses), np.tile(step, (5, 1)), atol=1e-12)
    np.testing.assert_allclose(integrate_targets(np.tile(step, (5, 1)), start), start @ poses, atol=1e-12)


def test_target_stats() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal([0, 0, 0.01, 0, 0, 1.0], [0.001, 0.002, 0.02, 0.03, 0.01, 0.3], (500, 6))
    stats = TargetStats.from_vectors(v)
    n = stats.normalize(v)
    np.testing.assert_allclose(n.mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(n.std(axis=0), 1, atol=1e-12)
    np.testing.assert_allclose(stats.denormalize(n), v, atol=1e-12)
    again = TargetStats.from_dict(stats.to_dict())
    np.testing.assert_array_equal(again.mean, stats.mean)
    np.testing.assert_array_equal(again.std, stats.std)


def test_target_stats_constant_component_and_errors() -> None:
    v = np.zeros((10, 6))
    v[:, 5] = np.linspace(0, 1, 10)
    stats = TargetStats.from_vectors(v)
    assert stats.std[0] == 1.0 and stats.std[5] > 0
    assert np.all(np.isfinite(stats.normalize(v)))
    with pytest.raises(DataError):
        TargetStats.from_vectors(np.zeros((0, 6)))
    with pytest.raises(DataError):
        TargetStats.from_dict({"mean": [0] * 5, "std": [1] * 5})
    with pytest.raises(DataError):
        TargetStats(mean=np.zeros(6), std=np.zeros(6))
