"""Build the network a config names (RAM-VO or a learned baseline)."""

from __future__ import annotations

import torch

from ..configs import RamvoConfig
from ..errors import ConfigError

MODELS = ("ramvo", "deepvo")


def build_model(cfg: RamvoConfig) -> torch.nn.Module:
    """A fresh model for ``cfg`` (weights initialised as the config says)."""
    if cfg.model == "ramvo":
        from .ramvo import RamVO

        return RamVO(cfg)
    if cfg.model == "deepvo":
        from ..baselines.deepvo import DeepVO

        return DeepVO(cfg, uncertainty=cfg.uncertainty)
    raise ConfigError(f"unknown model {cfg.model!r}; valid: {', '.join(MODELS)}")
