"""A fine-tuning blended with the weights it started from (weight-space ensembling, WiSE-FT).

``theta = (1 - alpha) theta_fine + alpha theta_init``, tensor by tensor, for two checkpoints of
one architecture; ``alpha = 0`` is the fine-tuning, 1 the weights it fine-tuned. Everything but
the weights (config, the fine-tuning's image and target statistics, camera, rate) is the
fine-tuning's: the blend predicts as the fine-tuned model does, with part of the pretraining's
weights. Where the two z-score their poses by other target statistics, the initial weights'
regressor is first made to output the fine-tuning's units (:func:`renormalise_output`: exact for
the poses; the image statistics, which differ little between a pretraining and its fine-tuning,
are not converted). A calibration of the fine-tuning's output is dropped. Integer tensors (indices) must be
equal in both.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import torch
from torch import Tensor

from ..checkpoint import INFERENCE_KEYS, load_checkpoint, save_checkpoint
from ..data.targets import TargetStats
from ..errors import CheckpointError

__all__ = ["REGRESSOR_HEADS", "blend_weights", "renormalise_output", "weights_in_units", "blend_checkpoint",
           "soup_checkpoint"]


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


#: The last layer of each head of RAM-VO's regressor and the pose components it outputs.
REGRESSOR_HEADS = {"regressor.rotation.2": slice(0, 3), "regressor.translation.2": slice(3, 6)}


def renormalise_output(weights: Mapping[str, Tensor], src: TargetStats, dst: TargetStats) -> dict[str, Tensor]:
    """RAM-VO weights trained on targets z-scored by ``src`` made to output them z-scored by ``dst``
    (the regressor's last layers scaled and shifted: the same poses in other units)."""
    if not all(f"{k}.weight" in weights and f"{k}.bias" in weights for k in REGRESSOR_HEADS):
        raise CheckpointError("the two checkpoints z-score their poses differently and the weights have no RAM-VO "
                              "regressor to convert: blend checkpoints with the same target statistics")
    out = dict(weights)
    gain = torch.as_tensor(src.std / dst.std)
    shift = torch.as_tensor((src.mean - dst.mean) / dst.std)
    for head, part in REGRESSOR_HEADS.items():
        w, b = weights[f"{head}.weight"], weights[f"{head}.bias"]
        out[f"{head}.weight"] = w * gain[part].to(w.dtype)[:, None]
        out[f"{head}.bias"] = b * gain[part].to(b.dtype) + shift[part].to(b.dtype)
    return out


def weights_in_units(state: Mapping[str, Any], units: TargetStats) -> dict[str, Tensor]:
    """A checkpoint state's weights made to output poses z-scored by ``units`` (its own weights
    where its target statistics are those already; else :func:`renormalise_output`)."""
    if state["target_stats"] == units.to_dict():
        return dict(state["model"])
    return renormalise_output(state["model"], TargetStats.from_dict(state["target_stats"]), units)


def _derived(state: Mapping[str, Any]) -> dict[str, Any]:
    """What a model derived from ``state``'s keeps of it: its inference keys, less the records
    (a calibration, a blend, a soup) that were true of ``state``'s weights only."""
    return {k: state[k] for k in INFERENCE_KEYS if k in state and k not in ("calibration", "blend", "soup")}


def blend_checkpoint(fine: str | os.PathLike[str], init: str | os.PathLike[str], alpha: float,
                     dst: str | os.PathLike[str]) -> Path:
    """Write to ``dst`` the inference checkpoint of ``fine`` with its weights blended with those of
    ``init`` (share ``alpha``), ``init``'s first put in ``fine``'s units; returns ``dst``. The
    checkpoint's ``blend`` records the two files and alpha."""
    state = load_checkpoint(fine)
    units = TargetStats.from_dict(state["target_stats"])
    kept = _derived(state)
    kept["model"] = blend_weights(state["model"], weights_in_units(load_checkpoint(init), units), float(alpha))
    kept["blend"] = {"fine": str(fine), "init": str(init), "alpha": float(alpha)}
    return save_checkpoint(dst, kept)


def soup_checkpoint(sources: list[str | os.PathLike[str]], dst: str | os.PathLike[str]) -> Path:
    """Write to ``dst`` the uniform average of the weights of several fine-tunings of one model from
    one start (a "model soup": other seeds of one recipe and fold); everything else is the first's.
    Each source's weights are first put in the first's units."""
    if not sources:
        raise CheckpointError("a soup needs at least one checkpoint")
    first = load_checkpoint(sources[0])
    units = TargetStats.from_dict(first["target_stats"])
    mean = dict(first["model"])
    for i, src in enumerate(sources[1:], start=2):  # running mean: mean_i = mean_{i-1} + (w_i - mean_{i-1}) / i
        mean = blend_weights(mean, weights_in_units(load_checkpoint(src), units), 1.0 / i)
    kept = _derived(first)
    kept["model"] = mean
    kept["soup"] = [str(p) for p in sources]
    return save_checkpoint(dst, kept)
