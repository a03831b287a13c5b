"""Build the network a config names: RAM-VO or the DeepVO baseline."""

from __future__ import annotations

from ..configs import RamvoConfig
from ..errors import ConfigError
from .base import VOModel
from .deepvo import DeepVO
from .ramvo import RamVO

MODEL_CLASSES: dict[str, type[VOModel]] = {"ramvo": RamVO, "deepvo": DeepVO}
MODELS = tuple(MODEL_CLASSES)


def model_class(cfg: RamvoConfig) -> type[VOModel]:
    """The class of the model ``cfg`` names; a clear error for an unknown one."""
    if cfg.model not in MODEL_CLASSES:
        raise ConfigError(f"unknown model {cfg.model!r}; valid: {', '.join(MODELS)}")
    return MODEL_CLASSES[cfg.model]


def build_model(cfg: RamvoConfig) -> VOModel:
    """A fresh model for ``cfg`` (weights initialised as the config says)."""
    cls = model_class(cfg)
    if cls is DeepVO:
        return DeepVO(cfg, uncertainty=cfg.uncertainty)
    return cls(cfg)


__all__ = ["build_model", "model_class", "MODEL_CLASSES", "MODELS"]
