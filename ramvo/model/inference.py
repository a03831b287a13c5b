"""How a trained model predicts: its ``infer`` (with the uncertainty head when it has one),
the function that is exported to ONNX, and the fused inference copy.

Below :mod:`ramvo.predict` (``Odometry``), :mod:`ramvo.export` (ONNX) and
:mod:`ramvo.train.validate`, which all run a model the same way.
"""

from __future__ import annotations

import copy
from typing import Any, NamedTuple

import torch
import torch.nn as nn


def has_uncertainty_head(model: torch.nn.Module) -> bool:
    """Whether ``model`` predicts the variance of its poses (ESP-VO's head, ``uncertainty=true``):
    what it declares in its ``uncertain`` attribute (:class:`ramvo.model.base.VOModel`, and the
    ONNX engine's model)."""
    return bool(getattr(model, "uncertain", False))


def infer_batch(model: torch.nn.Module, batch: torch.Tensor) -> tuple[Any, torch.Tensor | None]:
    """The prediction of a batch (the model's ``infer``), and the predicted log-variance of
    the normalised pose ``[B, 6]`` when the model has an uncertainty head (else None)."""
    if has_uncertainty_head(model):
        return model.forward_uncertain(batch)
    return model.infer(batch), None


class InferenceOutput(NamedTuple):
    """What an inference engine returns: the fields of :class:`~ramvo.model.ramvo.RamvoOutput`
    that prediction uses."""

    pose: torch.Tensor
    """``[B, 6]`` relative pose (roll, pitch, yaw, x, y, z), in the training targets' units."""
    locations: torch.Tensor
    """``[B, K T, 2]`` where each glimpse of the K prediction rollouts looked, (x, y) in [-1, 1]."""


class Inference(nn.Module):
    """``pair [B, 2, H, W]`` -> ``(pose [B, 6], locations [B, K T, 2])`` of ``model.infer``,
    plus ``log_var [B, 6]`` for a model with an uncertainty head: the function that is
    exported."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.uncertain = has_uncertainty_head(model)
        self.outputs = ["pose", "locations"] + (["log_var"] if self.uncertain else [])

    def forward(self, pair: torch.Tensor) -> tuple[torch.Tensor, ...]:
        if self.uncertain:
            out, log_var = self.model.forward_uncertain(pair)
            return out.pose, out.locations, log_var
        out = self.model.infer(pair)
        return out.pose, out.locations


def fused(model: nn.Module) -> nn.Module:
    """An inference copy of ``model`` with its coarse glimpse encoders fused
    (:meth:`ramvo.model.glimpse.GlimpseNetwork.fuse`): the same outputs, fewer
    convolution calls. Models without a glimpse network are returned as they are."""
    glimpse = getattr(model, "glimpse", None)
    if glimpse is None or not hasattr(glimpse, "fuse"):
        return model
    twin = copy.deepcopy(model)
    twin.glimpse.fuse()
    return twin


__all__ = ["has_uncertainty_head", "infer_batch", "InferenceOutput", "Inference", "fused"]
