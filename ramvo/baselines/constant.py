"""The floor every learned model must beat: constant motion and zero motion.

Constant motion predicts, for every pair of frames, the mean training-set step
length straight ahead (no rotation, translation ``(0, 0, d)`` along the camera's
optical axis, with ``d`` the mean length of the training steps). Zero motion
predicts the identity.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from ..geometry import integrate, relative_poses


def mean_step_length(trajectories: Iterable[np.ndarray]) -> float:
    """Mean translation length of consecutive-frame steps over ``[N,4,4]`` trajectories."""
    lengths = [np.linalg.norm(relative_poses(t)[:, :3, 3], axis=1) for t in trajectories]
    return float(np.concatenate(lengths).mean())


def constant_motion(n_poses: int, step: float) -> np.ndarray:
    """``[n_poses, 4, 4]``: identity, then ``step`` metres straight ahead per frame."""
    rel = np.tile(np.eye(4), (max(n_poses - 1, 0), 1, 1))
    rel[:, 2, 3] = step
    return integrate(rel)


def zero_motion(n_poses: int) -> np.ndarray:
    """``[n_poses, 4, 4]`` identities."""
    return np.tile(np.eye(4), (n_poses, 1, 1))
