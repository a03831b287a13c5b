"""The regressor network (paper, section III-D): last h_t -> 6-DoF relative pose."""

from __future__ import annotations

import torch
import torch.nn as nn


class Regressor(nn.Module):
    """``h_T [B, H]`` -> pose ``[B, 6]`` = (roll, pitch, yaw, x, y, z).

    A shared FC H->256 + ReLU, then two decoupled branches FC 256->32 + ReLU ->
    FC 32->3 with linear outputs: one for the Euler angles, one for the
    translation.
    """

    def __init__(self, hidden: int = 1024) -> None:
        super().__init__()
        self.shared = nn.Sequential(nn.Linear(hidden, 256), nn.ReLU())
        self.rotation = nn.Sequential(nn.Linear(256, 32), nn.ReLU(), nn.Linear(32, 3))
        self.translation = nn.Sequential(nn.Linear(256, 32), nn.ReLU(), nn.Linear(32, 3))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        """``[B, H]`` -> ``[B, 6]`` (roll, pitch, yaw, x, y, z)."""
        z = self.shared(h)
        return torch.cat([self.rotation(z), self.translation(z)], dim=1)
