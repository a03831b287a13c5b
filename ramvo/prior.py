"""A prior on a car's motion: frame to frame, a road vehicle turns about its vertical axis.

Between two frames 0.1 s apart a car's camera rolls and pitches back and forth about zero
(the ground truth of KITTI 00, 02, 04-10, 21,290 pairs: means within 0.005 deg, standard
deviations 0.15 and 0.18 deg a frame), while RAM-VO's reading of them on a drive it has not
seen can carry a bias of a few hundredths of a degree a frame, which integrates into a
trajectory that climbs or banks (0.05 deg a frame is 40 deg over 800 frames). The ``planar``
prior sets each predicted pair's roll and pitch to zero and keeps its yaw and translation: the
error it adds is the true per-frame roll and pitch, which do not accumulate; the bias it
removes does.

It is a prediction setting (``ramvo predict --prior planar``, ``Odometry.prior``), off by
default; it suits a camera rigidly mounted on a car, not a hand-held camera or a drone.
"""

from __future__ import annotations

import numpy as np

from .errors import PredictError

__all__ = ["PRIORS", "PLANAR_ZEROED", "check_prior", "apply_prior"]

#: The motion priors: none, or planar (roll and pitch of every pair set to zero).
PRIORS = ("none", "planar")
#: The components of ``(roll, pitch, yaw, x, y, z)`` the planar prior sets to zero.
PLANAR_ZEROED = (0, 1)


def check_prior(prior: str) -> str:
    """``prior`` if it is one of :data:`PRIORS`, else :class:`PredictError` naming them."""
    if prior not in PRIORS:
        raise PredictError(f"unknown motion prior {prior!r}; choose one of {', '.join(PRIORS)}")
    return prior


def apply_prior(vectors: np.ndarray, prior: str) -> np.ndarray:
    """Relative poses ``[..., 6]`` ``(roll, pitch, yaw, x, y, z)`` under the motion ``prior``
    (a new array; ``"none"`` returns a copy)."""
    out = np.array(vectors, dtype=np.float64, copy=True)
    if check_prior(prior) == "planar":
        out[..., list(PLANAR_ZEROED)] = 0.0
    return out
