"""The supervised losses: the paper's pose MSE, its sum over windows of consecutive pairs, and ESP-VO's Gaussian negative
log-likelihood for a model with an uncertainty head."""

from __future__ import annotations

import math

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


def window_loss(pred: Tensor, target: Tensor, window: int, rot_weight: float) -> Tensor:
    """Per-window loss of the summed motion. ``[N W, 6], [N W, 6] -> [N]``.

    Rows ``i W .. i W + W - 1`` are window ``i``'s consecutive pairs; its error is
    ``e = sum_j (pred_j - target_j) / sqrt(W)``, scored like a pair's,
    ``MSE(e_xyz) + k MSE(e_rpy)``: errors independent from pair to pair cost what they
    cost per pair, an error that persists along the window ``W`` times more.
    """
    if pred.shape != target.shape or pred.dim() != 2 or pred.shape[1] != 6:
        raise ModelError(f"window_loss needs two equal [N, 6] poses, got {list(pred.shape)} and {list(target.shape)}")
    if window < 1 or pred.shape[0] % window:
        raise ModelError(f"window_loss: {pred.shape[0]} rows are not whole windows of {window}")
    e = (pred - target).reshape(-1, window, 6).sum(dim=1) / math.sqrt(window)
    err = e ** 2
    return err[:, 3:].mean(dim=1) + rot_weight * err[:, :3].mean(dim=1)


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


__all__ = ["supervised_loss", "window_loss", "gaussian_nll"]
