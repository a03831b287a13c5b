"""A fine-tuning blended with the weights it started from (weight-space ensembling, WiSE-FT).

``theta = (1 - alpha) theta_fine + alpha theta_init``, tensor by tensor, for two checkpoints of
one architecture; ``alpha = 0`` is the fine-tuning, 1 the weights it fine-tuned. Everything but
the weights (config, the fine-tuning's image and target statistics, camera, rate) is the
fine-tuning's: the blend predicts as the fine-tuned model does, with part of the pretraining's
weights; a calibration of the fine-tuning's output is dropped. Integer tensors (indices) must be
equal in both.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import torch
from torch import Tensor

from ..checkpoint import INFERENCE_KEYS, load_checkpoint, save_checkpoint
from ..errors import CheckpointError

__all__ = ["blend_weights", "blend_checkpoint"]


def blend_weights(fine: Mapping[str, Tensor], init: Mapping[str, Tensor], alpha: float) -> dict[str, Tensor]:
    """``(1 - alpha) fine + alpha init`` of two state dicts with the same keys and shapes."""
    if not 0.0 <= alpha <= 1.0:
        raise CheckpointError(f"a blend's share of the initial weights is in [0, 1], got {alpha}")
    if fine.keys() != init.keys():
        missing = sorted(set(fine) ^ set(init))
        raise CheckpointError(f"the two weights are of different models (keys {', '.join(missing[:3])} "
                              "are in one only): blend a fine-tuning with the checkpoint it started from")
    out = {}
    for k, a in fine.items():
        b = init[k]
        if a.shape != b.shape:
            raise CheckpointError(f"the two weights are of different models ({k}: {list(a.shape)} against "
                                  f"{list(b.shape)}): blend a fine-tuning with the checkpoint it started from")
        if a.is_floating_point():
            out[k] = torch.lerp(a, b.to(a.dtype), alpha)
        elif torch.equal(a, b):
            out[k] = a.clone()
        else:
            raise CheckpointError(f"{k} holds integers that differ between the two weights: they cannot be blended")
    return out


def blend_checkpoint(fine: str | os.PathLike[str], init: str | os.PathLike[str], alpha: float,
                     dst: str | os.PathLike[str]) -> Path:
    """Write to ``dst`` the inference checkpoint of ``fine`` with its weights blended with those of
    ``init`` (share ``alpha``); returns ``dst``. ``fine``'s ``blend`` records the two files and alpha."""
    state = load_checkpoint(fine)
    base = load_checkpoint(init)
    # a calibration fitted to the fine-tuning's output does not hold for the blend's
    kept = {k: state[k] for k in INFERENCE_KEYS if k in state and k != "calibration"}
    kept["model"] = blend_weights(state["model"], base["model"], float(alpha))
    kept["blend"] = {"fine": str(fine), "init": str(init), "alpha": float(alpha)}
    for k in ("format_version", "kind"):
        kept.pop(k, None)
    return save_checkpoint(dst, kept)
