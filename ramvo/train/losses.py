"""The supervised losses: the paper's pose MSE, and ESP-VO's Gaussian negative
log-likelihood for a model with an uncertainty head."""

from __future__ import annotations

import torch
from torch import Tensor

from ..errors import ModelError


def supervised_loss(pred: Tensor, target: Tensor, rot_weight: float) -> tuple[Tensor, Tensor, Tensor]:
    """Per-sample ``L = MSE(xyz) + k MSE(rpy)``. ``[B,6], [B,6] -> ([B], [B], [B])``.

    Returns (L, translation part, rotation part).
    """
    err = (pred - target) ** 2
    rot = err[:, :3].mean(dim=1)
    trans = err[:, 3:].mean(dim=1)
    return trans + rot_weight * rot, trans, rot


def gaussian_nll(pred: torch.Tensor, log_var: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-sample Gaussian negative log-likelihood with a learned diagonal variance.

    ``0.5 * sum_i (exp(-s_i) (pred_i - target_i)^2 + s_i)`` with ``s = log_var``,
    summed over the 6 pose components (the constant ``3 log 2 pi`` is dropped).
    ``pred, log_var, target [B, 6] -> [B]``. The variance weighs each component,
    so no rotation weight is needed.
    """
    if not pred.shape == log_var.shape == target.shape:
        raise ModelError(f"gaussian_nll needs equal shapes, got pred {list(pred.shape)}, "
                         f"log_var {list(log_var.shape)}, target {list(target.shape)}")
    err = (pred - target) ** 2
    return 0.5 * (torch.exp(-log_var) * err + log_var).sum(dim=-1)


__all__ = ["supervised_loss", "gaussian_nll"]
