"""A checkpoint becomes a model in one place: :func:`load_model`.

Prediction (:class:`ramvo.predict.Odometry` and its onnxruntime twin), export and the
trainer's ``--init-from`` all go through here, so that a checkpoint's config, weights,
statistics, preprocessing and recording (camera and frame rate) are read and checked the
same way everywhere. The file itself is read by :func:`ramvo.checkpoint.load_checkpoint`
(``weights_only=True``: it never runs code).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import torch

from .checkpoint import load_checkpoint
from .configs import RamvoConfig
from .data.camera import Camera
from .data.preprocess import ImageStats, PreprocessSettings
from .data.targets import TargetStats
from .errors import CalibrationError, CheckpointError, RamvoError, first_line
from .model.base import VOModel
from .model.factory import build_model

__all__ = ["LoadedModel", "load_model", "load_weights", "recording"]


@dataclass
class LoadedModel:
    """Everything a checkpoint holds that running its model needs."""

    model: VOModel
    """The network with the checkpoint's weights, on the CPU, in eval mode."""
    config: RamvoConfig
    image_stats: ImageStats
    """The z-score of the training frames."""
    target_stats: TargetStats
    """The normalisation of the training targets (the model's outputs are in its units)."""
    settings: PreprocessSettings | None
    """How frames became inputs in training (None: a checkpoint that predates it, the config's size)."""
    camera: Camera | None
    """The training frames' camera (None: the checkpoint stores none)."""
    fps: float | None
    """The training frames' rate (None: the checkpoint stores none)."""
    path: Path
    state: dict[str, Any]
    """The whole checkpoint, for what else a caller reads (history, split, epoch)."""


def load_weights(model: torch.nn.Module, weights: Mapping[str, Any], where: str,
                 error: type[RamvoError] = CheckpointError) -> None:
    """Load ``weights`` into ``model`` strictly; ``error`` naming ``where`` when they do not fit."""
    try:
        model.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        lines = str(exc).splitlines()
        detail = lines[1].strip() if len(lines) > 1 else first_line(exc)
        raise error(f"{where}: weights do not match the config ({detail})") from None


def recording(state: Mapping[str, Any], path: str | os.PathLike[str]) -> tuple[Camera | None, float | None]:
    """The training camera and frame rate a checkpoint stores (None for each it lacks)."""
    camera, fps = state.get("camera"), state.get("fps")
    try:
        cam = Camera.from_dict(camera, f"checkpoint {path}: camera") if camera is not None else None
    except CalibrationError as exc:
        raise CheckpointError(str(exc)) from None
    if fps is not None and not (isinstance(fps, (int, float)) and 0 < float(fps) < float("inf")):
        raise CheckpointError(f"checkpoint {path}: fps must be a positive number, got {fps!r}")
    return cam, None if fps is None else float(fps)


def load_model(path: str | os.PathLike[str], overrides: Mapping[str, Any] | None = None,
               error: type[RamvoError] = CheckpointError) -> LoadedModel:
    """Read checkpoint ``path`` and rebuild its model (see :class:`LoadedModel`).

    ``overrides``: config fields to change first (only those that do not change the
    architecture make sense, e.g. ``predict_rollouts``); an invalid one raises ``error``.
    """
    p = Path(path)
    state = load_checkpoint(p)
    try:
        config = RamvoConfig.from_dict(state["config"])
    except Exception as exc:  # noqa: BLE001 - any config problem is a bad checkpoint
        raise CheckpointError(f"checkpoint {p} holds an invalid config: {exc}") from None
    changes = {k: v for k, v in (overrides or {}).items() if v is not None}
    if changes:
        try:
            config = config.replace(**changes)
        except RamvoError as exc:
            raise error(str(exc)) from None
    model = build_model(config)
    load_weights(model, state["model"], f"checkpoint {p} ({config.name!r})")
    model.eval()
    settings = PreprocessSettings.from_dict(state["preprocess"]) if "preprocess" in state else None
    camera, fps = recording(state, p)
    return LoadedModel(model, config, ImageStats.from_dict(state["image_stats"]),
                       TargetStats.from_dict(state["target_stats"]), settings, camera, fps, p, state)
