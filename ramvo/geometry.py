"""SE(3) poses, Euler angles and quaternions (numpy float64, batched).

Every function accepts arrays with any number of leading batch dimensions:
a pose is ``[..., 4, 4]``, a rotation ``[..., 3, 3]``.

Frames and Euler convention
---------------------------
Poses are expressed in the KITTI camera frame: ``x`` right, ``y`` down,
``z`` forward. A ramvo Euler vector is ordered ``(roll, pitch, yaw)`` in
radians with

* roll  = rotation about ``z`` (the forward axis),
* pitch = rotation about ``x`` (the right axis),
* yaw   = rotation about ``y`` (the down, i.e. vertical, axis),

composed as ``R = Ry(yaw) @ Rx(pitch) @ Rz(roll)``. This is SciPy's intrinsic
``'YXZ'`` sequence with angles ``[yaw, pitch, roll]``. Angles come back in
``(-pi, pi]`` for roll and yaw and ``[-pi/2, pi/2]`` for pitch. The
representation has a gimbal lock at ``pitch = +-90 deg``, which a car never
reaches; near it the angles are not unique but ``matrix_from_euler`` of the
returned angles still reproduces the matrix.

A horizontal image flip (``x -> -x``, ``R -> F R F`` with ``F = diag(-1, 1, 1)``)
negates roll, yaw and ``x`` and keeps pitch, ``y`` and ``z``.

A 6-vector pose is ``(roll, pitch, yaw, x, y, z)``.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np

from .errors import GeometryError

logger = logging.getLogger(__name__)

__all__ = [
    "compose",
    "invert",
    "rebase",
    "relative",
    "relative_poses",
    "integrate",
    "euler_from_matrix",
    "matrix_from_euler",
    "pose_to_vector",
    "vector_to_pose",
    "quat_from_matrix",
    "matrix_from_quat",
    "rotation_defect",
    "check_rotation",
    "orthonormalize",
    "to_homogeneous",
]

_EULER_SEQ = "YXZ"


def _rotation() -> type:
    """SciPy's ``Rotation`` (imported on first use: SciPy costs ~0.5 s to import)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def _as_array(x: np.ndarray, tail: tuple[int, ...], name: str) -> np.ndarray:
    """Convert to float64 and check the trailing shape."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim < len(tail) or a.shape[a.ndim - len(tail):] != tail:
        want = "[..., " + ", ".join(str(t) for t in tail) + "]"
        raise GeometryError(f"{name} must have shape {want}, got {list(a.shape)}")
    return a


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for poses ``[..., 4, 4]`` (broadcasting over leading dims)."""
    return np.matmul(_as_array(a, (4, 4), "a"), _as_array(b, (4, 4), "b"))


def invert(T: np.ndarray) -> np.ndarray:
    """Exact SE(3) inverse ``[R^T, -R^T t]`` of poses ``[..., 4, 4]``."""
    T = _as_array(T, (4, 4), "T")
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out



def rebase(poses: np.ndarray) -> np.ndarray:
    """Poses ``[N, 4, 4]`` re-expressed in the frame of the first, so that it is the identity
    (``inv(P_0) @ P_k``), as trajectories are compared and written."""
    poses = _as_array(poses, (4, 4), "poses")
    return invert(poses[0])[None] @ poses

def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of ``b`` seen from ``a``: ``inv(a) @ b``, shapes ``[..., 4, 4]``."""
    return np.matmul(invert(a), _as_array(b, (4, 4), "b"))


def relative_poses(poses: np.ndarray) -> np.ndarray:
    """Consecutive relative poses ``inv(T_t) @ T_{t+1}``: ``[N, 4, 4] -> [N-1, 4, 4]``."""
    poses = _as_array(poses, (4, 4), "poses")
    if poses.ndim != 3:
        raise GeometryError(f"poses must have shape [N, 4, 4], got {list(poses.shape)}")
    return relative(poses[:-1], poses[1:])


def integrate(rel: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Chain relative poses into absolute ones: ``[M, 4, 4] -> [M+1, 4, 4]``.

    The first pose is ``start`` (identity when None); then
    ``T_{t+1} = T_t @ rel_t``.
    """
    rel = _as_array(rel, (4, 4), "rel")
    if rel.ndim != 3:
        raise GeometryError(f"rel must have shape [M, 4, 4], got {list(rel.shape)}")
    out = np.empty((rel.shape[0] + 1, 4, 4), dtype=np.float64)
    out[0] = np.eye(4) if start is None else _as_array(start, (4, 4), "start")
    for i in range(rel.shape[0]):
        out[i + 1] = out[i] @ rel[i]
    return out


def euler_from_matrix(R: np.ndarray) -> np.ndarray:
    """Euler angles ``(roll, pitch, yaw)`` in radians: ``[..., 3, 3] -> [..., 3]``."""
    R = _as_array(R, (3, 3), "R")
    lead = R.shape[:-2]
    flat = R.reshape(-1, 3, 3)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3,))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*[Gg]imbal lock.*")
        ypr = _rotation().from_matrix(flat).as_euler(_EULER_SEQ)
    return ypr[:, ::-1].reshape(lead + (3,)).copy()


def matrix_from_euler(e: np.ndarray) -> np.ndarray:
    """Rotation matrices from ``(roll, pitch, yaw)``: ``[..., 3] -> [..., 3, 3]``."""
    e = _as_array(e, (3,), "e")
    lead = e.shape[:-1]
    flat = e.reshape(-1, 3)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3, 3))
    R = _rotation().from_euler(_EULER_SEQ, flat[:, ::-1]).as_matrix()
    return R.reshape(lead + (3, 3))


def pose_to_vector(T: np.ndarray) -> np.ndarray:
    """``[..., 4, 4] -> [..., 6]`` as ``(roll, pitch, yaw, x, y, z)``."""
    T = _as_array(T, (4, 4), "T")
    return np.concatenate([euler_from_matrix(T[..., :3, :3]), T[..., :3, 3]], axis=-1)


def vector_to_pose(v: np.ndarray) -> np.ndarray:
    """``[..., 6]`` ``(roll, pitch, yaw, x, y, z)`` -> poses ``[..., 4, 4]``."""
    v = _as_array(v, (6,), "v")
    out = np.zeros(v.shape[:-1] + (4, 4))
    out[..., :3, :3] = matrix_from_euler(v[..., :3])
    out[..., :3, 3] = v[..., 3:]
    out[..., 3, 3] = 1.0
    return out


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` (TUM order): ``[..., 3, 3] -> [..., 4]``."""
    R = _as_array(R, (3, 3), "R")
    lead = R.shape[:-2]
    flat = R.reshape(-1, 3, 3)
    if flat.shape[0] == 0:
        return np.zeros(lead + (4,))
    return _rotation().from_matrix(flat).as_quat().reshape(lead + (4,))


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions ``(x, y, z, w)``: ``[..., 4] -> [..., 3, 3]``.

    Quaternions are normalised; a zero or non-finite quaternion raises
    :class:`GeometryError`.
    """
    q = _as_array(q, (4,), "q")
    lead = q.shape[:-1]
    flat = q.reshape(-1, 4)
    if flat.shape[0] == 0:
        return np.zeros(lead + (3, 3))
    norms = np.linalg.norm(flat, axis=-1)
    if not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
        bad = int(np.flatnonzero(~np.isfinite(norms) | (norms < 1e-12))[0])
        raise GeometryError(f"quaternion {bad} is zero or not finite: {flat[bad].tolist()}")
    return _rotation().from_quat(flat).as_matrix().reshape(lead + (3, 3))


def rotation_defect(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-matrix ``max|R^T R - I|`` and ``|det R - 1|``: ``[..., 3, 3] -> ([...], [...])``."""
    R = _as_array(R, (3, 3), "R")
    gram = np.matmul(np.swapaxes(R, -1, -2), R)
    ortho = np.abs(gram - np.eye(3)).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    return ortho, det


def check_rotation(R: np.ndarray, tol: float = 1e-4) -> None:
    """Raise :class:`GeometryError` unless every ``R [..., 3, 3]`` is a rotation.

    A rotation is finite, orthonormal (``max|R^T R - I| <= tol``) and has
    ``|det R - 1| <= tol`` (so reflections are refused).
    """
    R = _as_array(R, (3, 3), "R")
    if not np.all(np.isfinite(R)):
        raise GeometryError("rotation matrix contains NaN or inf")
    ortho, det = rotation_defect(R)
    bad = (ortho > tol) | (det > tol)
    if np.any(bad):
        idx = np.unravel_index(int(np.flatnonzero(bad.ravel())[0]), bad.shape) if bad.ndim else ()
        o = float(ortho[idx])
        d = float(np.linalg.det(R[idx]))
        where = f" at index {tuple(int(i) for i in idx)}" if idx else ""
        raise GeometryError(
            f"not a rotation matrix{where}: max|R^T R - I| = {o:.3g}, det = {d:.6g} "
            f"(tolerance {tol:g}); a rotation is orthonormal with det +1"
        )


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm, via SVD) of each ``R [..., 3, 3]``.

    Useful for poses stored with few digits, whose blocks are rotations only to
    about ``1e-7``: :func:`invert` uses ``R^T`` and is exact only for true
    rotations.
    """
    R = _as_array(R, (3, 3), "R")
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return np.matmul(U, Vt)


def to_homogeneous(T34: np.ndarray) -> np.ndarray:
    """Append the row ``[0, 0, 0, 1]``: ``[..., 3, 4] -> [..., 4, 4]``."""
    T34 = _as_array(T34, (3, 4), "T34")
    out = np.zeros(T34.shape[:-2] + (4, 4))
    out[..., :3, :] = T34
    out[..., 3, 3] = 1.0
    return out
