"""The locator (policy) and the baseliner (critic) (paper, section III-C).

Both read the top LSTM state h_t *detached*, so the RL losses never reach the
glimpse network, the core or the regressor, and the supervised loss never
reaches them.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from torch.distributions import Independent, Normal


def _trunk(hidden: int) -> nn.Sequential:
    """FC H->256, ReLU, FC 256->32, ReLU."""
    return nn.Sequential(nn.Linear(hidden, 256), nn.ReLU(), nn.Linear(256, 32), nn.ReLU())


class Locator(nn.Module):
    """Gaussian location policy with a learned standard deviation.

    mean = tanh(FC 32->2), std = std_min + (std_max - std_min) * sigmoid(FC 32->2),
    both over the trunk features of the detached state. The heads start with
    small weights: every mean near the centre, every std near ``std_init``.
    """

    def __init__(self, hidden: int = 1024, std_init: float = 0.17, std_min: float = 0.01,
                 std_max: float = 0.5) -> None:
        super().__init__()
        self.std_min, self.std_max = std_min, std_max
        self.trunk = _trunk(hidden)
        self.mean_head = nn.Linear(32, 2)
        self.std_head = nn.Linear(32, 2)
        self._std_bias = math.log((std_init - std_min) / (std_max - std_init))  # sigmoid^-1
        self.reset_heads()

    def reset_heads(self) -> None:
        for head in (self.mean_head, self.std_head):
            nn.init.normal_(head.weight, std=0.01)
            nn.init.zeros_(head.bias)
        nn.init.constant_(self.std_head.bias, self._std_bias)

    def forward(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``states [N, H]`` -> ``mean [N, 2]`` in (-1, 1), ``std [N, 2]`` in (std_min, std_max)."""
        z = self.trunk(states.detach())
        mean = torch.tanh(self.mean_head(z))
        std = self.std_min + (self.std_max - self.std_min) * torch.sigmoid(self.std_head(z))
        return mean, std

    def distribution(self, states: torch.Tensor) -> Independent:
        """The policy pi(l | h) at ``states [N, H]``: a 2-D diagonal Gaussian (batch shape [N])."""
        mean, std = self(states)
        return Independent(Normal(mean, std), 1)


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Log-density ``[...]`` of ``x [..., 2]`` under the diagonal Gaussian (mean, std)."""
    z = (x - mean) / std
    return (-0.5 * z * z - torch.log(std) - 0.5 * math.log(2 * math.pi)).sum(-1)


class Baseliner(nn.Module):
    """State value b_t: FC H->256, ReLU, FC 256->32, ReLU, FC 32->1 on the detached state."""

    def __init__(self, hidden: int = 1024) -> None:
        super().__init__()
        self.trunk = _trunk(hidden)
        self.head = nn.Linear(32, 1)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """``states [N, H]`` -> ``b [N]``."""
        return self.head(self.trunk(states.detach())).squeeze(-1)


__all__ = ["Locator", "Baseliner", "gaussian_log_prob"]
