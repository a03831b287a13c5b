"""Regression targets: the relative motion between consecutive frames.

A target is the 6-vector ``(roll, pitch, yaw, x, y, z)`` of
``inv(T_t) @ T_{t+1}``, i.e. the pose of frame ``t+1`` in the camera frame of
frame ``t`` (see :mod:`ramvo.geometry` for the Euler convention). The network
regresses targets normalised per component with the training split's
:class:`TargetStats`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DataError
from ..geometry import integrate, invert, pose_to_vector, relative_poses, vector_to_pose

logger = logging.getLogger(__name__)

__all__ = ["TARGET_NAMES", "relative_targets", "skip_targets", "inverse_targets", "integrate_targets",
           "TargetStats"]

TARGET_NAMES: tuple[str, ...] = ("roll", "pitch", "yaw", "x", "y", "z")

#: A component whose spread is below this is left unscaled (std stored as 1).
_MIN_STD = 1e-8


def relative_targets(poses: np.ndarray) -> np.ndarray:
    """Targets of an absolute trajectory: poses ``[N, 4, 4]`` -> ``[N-1, 6]`` float64."""
    return pose_to_vector(relative_poses(poses))


def skip_targets(poses: np.ndarray) -> np.ndarray:
    """Targets two frames apart, frame ``t`` to ``t+2``: poses ``[N, 4, 4]`` -> ``[N-2, 6]`` float64."""
    return pose_to_vector(invert(poses[:-2]) @ poses[2:])


def inverse_targets(vectors: np.ndarray) -> np.ndarray:
    """The motions played backwards: targets ``[..., 6]`` -> the targets of their inverses."""
    return pose_to_vector(invert(vector_to_pose(vectors)))


def integrate_targets(vectors: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Chain targets ``[M, 6]`` into absolute poses ``[M+1, 4, 4]`` (first = ``start`` or identity)."""
    return integrate(vector_to_pose(vectors), start)


@dataclass
class TargetStats:
    """Per-component mean and std of targets, both ``[6]`` float64."""

    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self) -> None:
        self.mean = np.asarray(self.mean, dtype=np.float64).reshape(-1)
        self.std = np.asarray(self.std, dtype=np.float64).reshape(-1)
        if self.mean.shape != (6,) or self.std.shape != (6,):
            raise DataError(f"target statistics need 6 means and 6 stds, got {self.mean.size} and {self.std.size}")
        if not (np.all(np.isfinite(self.mean)) and np.all(np.isfinite(self.std)) and np.all(self.std > 0)):
            raise DataError("target statistics must be finite with positive stds")

    @classmethod
    def from_vectors(cls, vectors: np.ndarray, weights: np.ndarray | None = None) -> "TargetStats":
        """Statistics of targets ``[M, 6]``, each weighted by ``weights [M]`` if given (a
        mixture of kinds of pair); a constant component keeps std 1."""
        v = np.asarray(vectors, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 6 or v.shape[0] == 0:
            raise DataError(f"target statistics need targets of shape [M>0, 6], got {list(v.shape)}")
        w = np.ones(len(v)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
        if w.shape != (len(v),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise DataError(f"target weights must be {len(v)} finite non-negative numbers with a positive sum")
        mean = np.average(v, axis=0, weights=w)
        std = np.sqrt(np.average((v - mean) ** 2, axis=0, weights=w))
        flat = std < _MIN_STD
        if np.any(flat):
            names = ", ".join(n for n, f in zip(TARGET_NAMES, flat) if f)
            logger.warning("target component(s) %s are constant in the training data; left unscaled", names)
            std = np.where(flat, 1.0, std)
        return cls(mean=mean, std=std)

    def normalize(self, vectors: np.ndarray) -> np.ndarray:
        """``(v - mean) / std`` over the last axis ``[..., 6]``."""
        return (np.asarray(vectors, dtype=np.float64) - self.mean) / self.std

    def denormalize(self, vectors: np.ndarray) -> np.ndarray:
        """``v * std + mean`` over the last axis ``[..., 6]``."""
        return np.asarray(vectors, dtype=np.float64) * self.std + self.mean

    def std_from_log_var(self, log_var: Any) -> np.ndarray:
        """Standard deviations in the targets' units from the log-variance ``[M, 6]`` of the
        normalised targets (a tensor or an array), float64."""
        if hasattr(log_var, "detach"):
            log_var = log_var.detach().double().cpu().numpy()
        return np.exp(0.5 * np.asarray(log_var, np.float64)) * self.std

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TargetStats":
        try:
            return cls(mean=np.asarray(data["mean"], dtype=np.float64), std=np.asarray(data["std"], dtype=np.float64))
        except (KeyError, TypeError, ValueError):
            raise DataError(f"target statistics need lists 'mean' and 'std', got {data!r}") from None
