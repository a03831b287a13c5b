"""Model cost: parameter counts, multiply-accumulates and weight bytes per image pair, data fraction.

Each model class computes its own (:class:`ramvo.model.base.VOModel`): RAM-VO's counts
are traced on a model built on the ``meta`` device (no memory, no arithmetic), so they
are instant even for H = 1024 and always agree with the code; DeepVO's are analytic.
"""

from __future__ import annotations

from ..configs import RamvoConfig
from ..errors import ModelError
from .factory import model_class
from .ramvo import RamVO

PARTS = RamVO.PARTS


def _ramvo_only(cfg: RamvoConfig) -> None:
    if cfg.model != "ramvo":
        raise ModelError(f"no per-part cost for model {cfg.model!r}; parts are RAM-VO's "
                         f"({', '.join(PARTS)})")


def param_counts(cfg: RamvoConfig) -> dict[str, int]:
    """``params``: the paper's count (glimpse + core + regressor, 16,543,494 for H = 1024);
    ``params_total``: with the locator and the baseliner."""
    return model_class(cfg).param_counts(cfg)


def macs_by_part(cfg: RamvoConfig) -> dict[str, int]:
    """Multiply-accumulates of one batch-1 prediction of one pair, per RAM-VO part.

    Convolutions, linear layers and LSTM cells (their two matrix products) are
    counted, for every glimpse; pooling, normalisation and element-wise
    operations are not. The locator runs T-1 times, the baseliner too (it is
    needed for training only).
    """
    _ramvo_only(cfg)
    return RamVO.cost_by_part(cfg)[0]


def weight_bytes_by_part(cfg: RamvoConfig) -> dict[str, int]:
    """Bytes of parameters read by one batch-1 prediction of one pair, per RAM-VO part.

    Every call of a convolution, linear layer or LSTM cell reads its weights
    once: T times per pair for the glimpse network and the core. At batch 1
    these products are matrix-vector products, so this traffic, not the
    arithmetic, bounds their speed once the weights outgrow the caches.
    """
    _ramvo_only(cfg)
    return RamVO.cost_by_part(cfg)[1]


def weight_bytes_per_pair(cfg: RamvoConfig) -> int:
    """Bytes of weights one batch-1 prediction reads (RAM-VO's baseliner left out, as in
    :func:`macs_per_pair`; DeepVO reads each of its weights once per pair)."""
    return model_class(cfg).weight_bytes_per_pair(cfg)


def macs_per_pair(cfg: RamvoConfig) -> int:
    """Inference multiply-accumulates per image pair (RAM-VO: glimpse, core, locator and regressor)."""
    return model_class(cfg).macs_per_pair(cfg)


def data_fraction(cfg: RamvoConfig) -> float:
    """Fraction of the input pixels one prediction reads: T * scales * patch^2 / (H * W) for
    RAM-VO (0.0569 for 8 glimpses of 3 x 32 x 32 on 1200 x 360, the paper's 5.7 %), 1 for DeepVO."""
    return model_class(cfg).data_fraction(cfg)


__all__ = ["param_counts", "macs_by_part", "macs_per_pair", "weight_bytes_by_part", "weight_bytes_per_pair",
           "data_fraction", "PARTS"]
