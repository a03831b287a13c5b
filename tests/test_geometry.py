"""Tests of ramvo.geometry: SE(3) algebra, Euler convention, quaternions."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import KITTI_POSES, needs_poses
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ramvo import geometry as g
from ramvo.errors import GeometryError

KITTI_00 = KITTI_POSES / "00.txt"

angle = st.floats(-np.pi, np.pi, allow_nan=False)
pitch_angle = st.floats(-np.pi / 2 + 1e-2, np.pi / 2 - 1e-2, allow_nan=False)
coord = st.floats(-100, 100, allow_nan=False)


def random_poses(rng: np.random.Generator, n: int, step: float = 1.0) -> np.ndarray:
    """``[n, 4, 4]`` random rigid motions."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.normal(scale=step, size=(n, 3))
    return T


def Rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# ---------------------------------------------------------------- SE(3) algebra


def test_invert_is_exact_inverse() -> None:
    T = random_poses(np.random.default_rng(0), 50)
    assert np.allclose(g.invert(T) @ T, np.eye(4), atol=1e-12)
    assert np.allclose(g.compose(T, g.invert(T)), np.eye(4), atol=1e-12)
    assert np.allclose(g.invert(T[0]), np.linalg.inv(T[0]), atol=1e-12)


def test_relative_and_compose() -> None:
    a, b = random_poses(np.random.default_rng(1), 2)
    assert np.allclose(g.relative(a, b), np.linalg.inv(a) @ b, atol=1e-12)
    assert np.allclose(g.compose(a, g.relative(a, b)), b, atol=1e-12)


def test_relative_poses_shapes_and_values() -> None:
    T = random_poses(np.random.default_rng(2), 5)
    rel = g.relative_poses(T)
    assert rel.shape == (4, 4, 4)
    assert np.allclose(rel[2], np.linalg.inv(T[2]) @ T[3], atol=1e-12)


def test_integrate_start_and_identity() -> None:
    rel = random_poses(np.random.default_rng(3), 4)
    out = g.integrate(rel)
    assert out.shape == (5, 4, 4)
    assert np.array_equal(out[0], np.eye(4))
    start = random_poses(np.random.default_rng(4), 1)[0]
    out2 = g.integrate(rel, start=start)
    assert np.allclose(out2[0], start)
    assert np.allclose(out2[4], start @ rel[0] @ rel[1] @ rel[2] @ rel[3], atol=1e-12)
    assert g.integrate(np.zeros((0, 4, 4))).shape == (1, 4, 4)


def test_integrate_1000_relative_poses_equals_direct_product() -> None:
    rng = np.random.default_rng(5)
    T = random_poses(rng, 1000, step=0.5)
    # small rotations, as between video frames
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.02, size=(1000, 3))).as_matrix()
    out = g.integrate(T)
    direct = np.eye(4)
    for M in T:
        direct = direct @ M
    assert np.allclose(out[-1], direct, atol=1e-9)
    assert np.allclose(g.relative_poses(out), T, atol=1e-9)


@needs_poses
def test_relative_integrate_round_trip_on_kitti_00() -> None:
    T = np.loadtxt(KITTI_00).reshape(-1, 3, 4)
    T = g.to_homogeneous(T)
    # the file is written with 7 digits: project onto SO(3) so that R^T is the inverse
    T[:, :3, :3] = g.orthonormalize(T[:, :3, :3])
    back = g.integrate(g.relative_poses(T), start=T[0])
    assert np.abs(back - T).max() < 1e-9


def test_shape_errors() -> None:
    with pytest.raises(GeometryError, match=r"\[\.\.\., 4, 4\]"):
        g.invert(np.eye(3))
    with pytest.raises(GeometryError):
        g.relative_poses(np.eye(4))
    with pytest.raises(GeometryError):
        g.matrix_from_euler(np.zeros(2))


# ---------------------------------------------------------------- Euler convention


def test_euler_convention_matches_documented_product() -> None:
    roll, pitch, yaw = 0.3, -0.2, 1.1
    R = g.matrix_from_euler(np.array([roll, pitch, yaw]))
    assert np.allclose(R, Ry(yaw) @ Rx(pitch) @ Rz(roll), atol=1e-12)
    scipy_R = Rotation.from_euler("YXZ", [yaw, pitch, roll]).as_matrix()
    assert np.allclose(R, scipy_R, atol=1e-12)


def test_single_axis_meaning() -> None:
    # yaw turns about the vertical (y, down) axis: forward z moves towards +x for yaw > 0
    R = g.matrix_from_euler(np.array([0.0, 0.0, 0.1]))
    assert np.allclose(R, Ry(0.1))
    assert np.allclose(g.euler_from_matrix(Rz(0.2)), [0.2, 0, 0], atol=1e-12)
    assert np.allclose(g.euler_from_matrix(Rx(0.2)), [0, 0.2, 0], atol=1e-12)
    assert np.allclose(g.euler_from_matrix(Ry(0.2)), [0, 0, 0.2], atol=1e-12)


@given(roll=angle, pitch=pitch_angle, yaw=angle)
@settings(max_examples=200, deadline=None)
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    e = np.array([roll, pitch, yaw])
    R = g.matrix_from_euler(e)
    back = g.euler_from_matrix(R)
    assert np.allclose(g.matrix_from_euler(back), R, atol=1e-10)
    # the angles themselves come back, modulo 2 pi
    d = (back - e + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(d, 0, atol=1e-7)


def test_euler_wraps_at_pi() -> None:
    e = np.array([np.pi + 0.1, 0.0, -np.pi - 0.2])
    back = g.euler_from_matrix(g.matrix_from_euler(e))
    assert np.allclose(back, [-np.pi + 0.1, 0.0, np.pi - 0.2], atol=1e-12)
    assert np.all(np.abs(back) <= np.pi)


@given(roll=angle, yaw=angle, offset=st.floats(-1e-3, 1e-3), sign=st.sampled_from([-1.0, 1.0]))
@example(roll=3.0, yaw=0.0, offset=5.960464477539063e-08, sign=-1.0)  # inside SciPy's gimbal threshold
@settings(max_examples=100, deadline=None)
def test_near_gimbal_matrix_round_trip(roll: float, yaw: float, offset: float, sign: float) -> None:
    e = np.array([roll, sign * (np.pi / 2 - abs(offset)), yaw])
    R = g.matrix_from_euler(e)
    back = g.euler_from_matrix(R)
    # within 1e-7 rad of +-pi/2 SciPy takes the pitch as gimbal lock and sets one angle to 0:
    # entries scaled by cos(pitch) (<= 1e-7 there) may change sign, an error of up to 2e-7
    assert np.allclose(g.matrix_from_euler(back), R, atol=3e-7)


def test_horizontal_flip_negates_roll_yaw_and_x() -> None:
    F = np.diag([-1.0, 1.0, 1.0])
    v = np.array([0.05, -0.03, 0.2, 0.4, -0.1, 1.3])
    T = g.vector_to_pose(v)
    Ff = np.eye(4)
    Ff[:3, :3] = F
    flipped = g.pose_to_vector(Ff @ T @ Ff)
    assert np.allclose(flipped, v * np.array([-1, 1, -1, -1, 1, 1]), atol=1e-12)


@given(st.lists(st.floats(-3, 3), min_size=6, max_size=6))
@settings(max_examples=100, deadline=None)
def test_pose_vector_round_trip(vals: list[float]) -> None:
    v = np.array(vals)
    v[1] = np.clip(v[1], -1.5, 1.5)
    T = g.vector_to_pose(v)
    assert np.allclose(g.pose_to_vector(T), v, atol=1e-9)


def test_batch_shapes() -> None:
    e = np.random.default_rng(6).uniform(-1, 1, size=(2, 3, 3))
    R = g.matrix_from_euler(e)
    assert R.shape == (2, 3, 3, 3)
    assert g.euler_from_matrix(R).shape == (2, 3, 3)
    assert np.allclose(g.euler_from_matrix(R), e, atol=1e-12)
    v = np.zeros((4, 5, 6))
    assert g.vector_to_pose(v).shape == (4, 5, 4, 4)
    assert g.pose_to_vector(g.vector_to_pose(v)).shape == (4, 5, 6)
    assert g.quat_from_matrix(R).shape == (2, 3, 4)
    assert g.euler_from_matrix(np.zeros((0, 3, 3))).shape == (0, 3)


# ---------------------------------------------------------------- quaternions


def test_quaternion_order_is_xyzw() -> None:
    q = g.quat_from_matrix(Rz(np.pi / 2))
    assert np.allclose(q, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    assert np.allclose(g.quat_from_matrix(np.eye(3)), [0, 0, 0, 1])


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1))
@settings(max_examples=200, deadline=None)
def test_quaternion_round_trip(q: list[float]) -> None:
    qa = np.array(q) / np.linalg.norm(q)
    R = g.matrix_from_quat(qa)
    back = g.quat_from_matrix(R)
    # q and -q are the same rotation
    assert min(np.abs(back - qa).max(), np.abs(back + qa).max()) < 1e-9
    assert np.allclose(g.matrix_from_quat(back), R, atol=1e-12)


def test_zero_quaternion_is_refused() -> None:
    with pytest.raises(GeometryError, match="zero"):
        g.matrix_from_quat(np.zeros(4))


# ---------------------------------------------------------------- checks


def test_check_rotation_accepts_rotations() -> None:
    g.check_rotation(Rotation.random(10, random_state=7).as_matrix())
    g.check_rotation(np.eye(3))


@pytest.mark.parametrize(
    "R, what",
    [
        (np.diag([1.0, 1.0, -1.0]), "det"),
        (1.01 * np.eye(3), "R\\^T R"),
        (np.array([[1, 0.01, 0], [0, 1, 0], [0, 0, 1.0]]), "R\\^T R"),
        (np.full((3, 3), np.nan), "NaN"),
    ],
)
def test_check_rotation_refuses(R: np.ndarray, what: str) -> None:
    with pytest.raises(GeometryError, match=what):
        g.check_rotation(R)


def test_check_rotation_names_the_index() -> None:
    R = np.tile(np.eye(3), (3, 1, 1))
    R[2] *= 2
    with pytest.raises(GeometryError, match=r"index \(2,\)"):
        g.check_rotation(R)


def test_orthonormalize_and_homogeneous() -> None:
    R = Rotation.random(5, random_state=8).as_matrix() + 1e-4
    P = g.orthonormalize(R)
    g.check_rotation(P, tol=1e-12)
    assert np.abs(P - R).max() < 1e-3
    T = g.to_homogeneous(np.zeros((2, 3, 4)))
    assert T.shape == (2, 4, 4)
    assert np.array_equal(T[:, 3], np.tile([0, 0, 0, 1.0], (2, 1)))
