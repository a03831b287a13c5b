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

    With ``anchors [T, 2]`` (an anchored policy) the mean of glimpse t is
    ``tanh(anchor_logits[t] + FC 32->2)``: the per-step anchors start at
    ``anchors`` and are learned with the rest of the policy, the state moves
    each glimpse around its anchor.
    """

    def __init__(self, hidden: int = 1024, std_init: float = 0.17, std_min: float = 0.01,
                 std_max: float = 0.5, anchors: torch.Tensor | None = None) -> None:
        super().__init__()
        self.std_min, self.std_max = std_min, std_max
        self.trunk = _trunk(hidden)
        self.mean_head = nn.Linear(32, 2)
        self.std_head = nn.Linear(32, 2)
        self._std_bias = math.log((std_init - std_min) / (std_max - std_init))  # sigmoid^-1
        self.anchor_logits: nn.Parameter | None = None
        if anchors is not None:
            self.anchor_logits = nn.Parameter(torch.atanh(anchors.clamp(-0.99, 0.99)).clone())
        self.reset_heads()

    def reset_heads(self) -> None:
        for head in (self.mean_head, self.std_head):
            nn.init.normal_(head.weight, std=0.01)
            nn.init.zeros_(head.bias)
        nn.init.constant_(self.std_head.bias, self._std_bias)

    def forward(self, states: torch.Tensor, steps: torch.Tensor | int | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``states [N, H]`` -> ``mean [N, 2]`` in (-1, 1), ``std [N, 2]`` in (std_min, std_max).

        ``steps``: the glimpse index of each state (an int for all, or ``[N]``); read by an
        anchored policy only.
        """
        z = self.trunk(states.detach())
        shift = self.mean_head(z)
        if self.anchor_logits is not None:
            if steps is None:
                raise ValueError("an anchored locator needs the glimpse index of each state")
            shift = shift + self.anchor_logits[steps]
        mean = torch.tanh(shift)
        std = self.std_min + (self.std_max - self.std_min) * torch.sigmoid(self.std_head(z))
        return mean, std

    def anchors(self) -> torch.Tensor | None:
        """``[T, 2]`` the current anchors (where each glimpse looks from an uninformative state)."""
        return None if self.anchor_logits is None else torch.tanh(self.anchor_logits.detach())

    def distribution(self, states: torch.Tensor, steps: torch.Tensor | int | None = None) -> Independent:
        """The policy pi(l | h) at ``states [N, H]``: a 2-D diagonal Gaussian (batch shape [N])."""
        mean, std = self(states, steps)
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
