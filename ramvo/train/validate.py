"""Prediction over a :class:`~ramvo.data.dataset.PairDataset` as the model predicts
(its ``infer``): the trainer's validation and the experiments' evaluation."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..data.targets import TargetStats
from ..model.inference import has_uncertainty_head, infer_batch


@torch.no_grad()
def _predict_normalised(
    model: torch.nn.Module, dataset: Any, device: torch.device | str, batch_size: int
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None, float | None]:
    """Normalised poses ``[M, 6]``, log-variances (or None), targets (or None) and the mean
    normalised supervised loss (or None) of a :class:`PairDataset`, in order."""
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=0)
    has_targets = getattr(dataset, "has_targets", True)
    poses, log_vars, targets, losses = [], [], [], []
    for pair, target in loader:
        out, log_var = infer_batch(model, pair.to(device))
        poses.append(out.pose.cpu())
        if log_var is not None:
            log_vars.append(log_var.cpu())
        if has_targets:
            targets.append(target)
            losses.append(float(((out.pose.cpu() - target) ** 2).mean()) * len(pair))
    loss = sum(losses) / len(dataset) if losses else None
    return (torch.cat(poses), torch.cat(log_vars) if log_vars else None,
            torch.cat(targets) if targets else None, loss)


def predict_dataset(
    model: torch.nn.Module,
    dataset: Any,
    target_stats: TargetStats,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
) -> tuple[np.ndarray, float | None]:
    """Run ``model`` over a :class:`PairDataset` as it predicts (its ``infer``).

    Returns the denormalised relative vectors ``[M, 6]`` (float64) and the mean
    normalised supervised loss (None if the dataset has no targets).
    """
    pose, _, _, loss = _predict_normalised(model, dataset, device, batch_size)
    return target_stats.denormalize(pose.double().numpy()), loss


def predict_dataset_sigma(
    model: torch.nn.Module,
    dataset: Any,
    target_stats: TargetStats,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Like :func:`predict_dataset` for a model with an uncertainty head (ESP-VO's ``forward_uncertain``).

    Returns the denormalised relative vectors ``[M, 6]``, their predicted
    standard deviations ``[M, 6]`` in the same units (the head predicts the
    log-variance of the normalised targets), and the denormalised targets
    ``[M, 6]`` (None if the dataset has none), all float64.
    """
    if not has_uncertainty_head(model):
        raise ValueError(f"{type(model).__name__} has no uncertainty head")
    pose, log_var, target, _ = _predict_normalised(model, dataset, device, batch_size)
    assert log_var is not None
    truth = target_stats.denormalize(target.double().numpy()) if target is not None else None
    return target_stats.denormalize(pose.double().numpy()), target_stats.std_from_log_var(log_var), truth


__all__ = ["predict_dataset", "predict_dataset_sigma"]
