"""The configs ``ramvo bench`` can name and what each one costs without being built."""

from __future__ import annotations

from typing import Any, Sequence

from ..configs import RamvoConfig, get_config
from ..errors import BenchError
from ..model.factory import model_class

CLASSICAL = "classical"
"""The OpenCV baseline's name on the command line."""
WHOLE_IMAGE_BATCHES: dict[str, int] = {"throughput": 4, "train": 2}
"""Smaller batches for whole-image models (DeepVO): its conv1 output alone is 28 MB per pair
at 1200 x 360 (0.9 GB at batch 32, kept for the backward), its 494M parameters take 8 GB
with their gradients and Adam's state, and one pair takes about a second."""


def resolve_config(name: str, overrides: Sequence[str] = ()) -> RamvoConfig | None:
    """The :class:`RamvoConfig` of the preset ``name``; :data:`CLASSICAL` gives None."""
    if name == CLASSICAL:
        if overrides:
            raise BenchError("--set applies to network configs; 'classical' takes no overrides")
        return None
    return get_config(name, overrides)


def whole_image(cfg: RamvoConfig | None) -> bool:
    """Whether the config's model reads every pixel of a pair (DeepVO, classical VO)."""
    return cfg is None or model_class(cfg).whole_image


def counts(name: str, cfg: RamvoConfig | None) -> dict[str, Any]:
    """Parameter counts, MACs, GFLOP, weights read and data fraction of one config
    (no model is built)."""
    if cfg is None:  # classical VO: no learned parameters, reads every pixel
        return {"config": name, "model": CLASSICAL, "whole_image": True, "params": 0, "params_total": 0,
                "macs_per_pair": None, "gflop_per_pair": None, "weight_mb_per_pair": None,
                "data_fraction": 1.0}
    cls = model_class(cfg)
    macs = cls.macs_per_pair(cfg)
    return {"config": name, "model": cfg.model, "whole_image": cls.whole_image, **cls.param_counts(cfg),
            "macs_per_pair": macs, "gflop_per_pair": 2 * macs / 1e9,
            "weight_mb_per_pair": cls.weight_bytes_per_pair(cfg) / 1e6,
            "data_fraction": cls.data_fraction(cfg)}


__all__ = ["CLASSICAL", "WHOLE_IMAGE_BATCHES", "resolve_config", "whole_image", "counts"]
