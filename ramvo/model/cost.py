"""Model cost: parameter counts, multiply-accumulates and weight bytes per image pair, data fraction.

Counts are measured on a model built on the ``meta`` device (no memory, no
arithmetic), so they are instant even for H = 1024 and always agree with the
code in :mod:`ramvo.model`.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from ramvo.configs import RamvoConfig
from ramvo.errors import ModelError

PARTS = ("glimpse", "core", "locator", "baseliner", "regressor")


def _meta_model(cfg: RamvoConfig) -> nn.Module:
    if cfg.model != "ramvo":
        raise ModelError(f"no cost model for model {cfg.model!r} here; "
                         "this module covers model=ramvo")
    from ramvo.model.ramvo import RamVO

    with torch.device("meta"):
        return RamVO(cfg)


def param_counts(cfg: RamvoConfig) -> dict[str, int]:
    """``params``: the paper's count (glimpse + core + regressor, 16,543,494 for H = 1024);
    ``params_total``: with the locator and the baseliner."""
    if cfg.model == "deepvo":
        from ramvo.baselines.deepvo import deepvo_param_count

        n = deepvo_param_count(cfg, uncertainty=cfg.uncertainty)
        return {"params": n, "params_total": n}
    model = _meta_model(cfg)
    return {"params": model.paper_param_count(), "params_total": model.total_param_count()}


def _traced(cfg: RamvoConfig) -> tuple[dict[str, int], dict[str, int]]:
    """Multiply-accumulates and weight bytes of one deterministic forward of one pair, per part."""
    model = _meta_model(cfg)
    macs = dict.fromkeys(PARTS, 0)
    weights = dict.fromkeys(PARTS, 0)

    def hook_for(part: str):
        def hook(module: nn.Module, inputs: tuple, output) -> None:
            if isinstance(module, nn.Conv2d):
                k = module.kernel_size[0] * module.kernel_size[1]
                macs[part] += output[0].numel() * (module.in_channels // module.groups) * k
            elif isinstance(module, nn.Linear):
                macs[part] += output[0].numel() * module.in_features
            elif isinstance(module, nn.LSTMCell):
                macs[part] += 4 * module.hidden_size * (module.input_size + module.hidden_size)
            weights[part] += sum(p.numel() * p.element_size() for p in module.parameters(recurse=False))
        return hook

    for part in PARTS:
        for module in getattr(model, part).modules():
            if isinstance(module, (nn.Conv2d, nn.Linear, nn.LSTMCell)):
                module.register_forward_hook(hook_for(part))
    pair = torch.zeros(1, 2, cfg.height, cfg.width, device="meta")
    with torch.no_grad():
        model.infer(pair)
    return macs, weights


def macs_by_part(cfg: RamvoConfig) -> dict[str, int]:
    """Multiply-accumulates of one deterministic forward of one pair, per part.

    Convolutions, linear layers and LSTM cells (their two matrix products) are
    counted, for every glimpse; pooling, normalisation and element-wise
    operations are not. The locator runs T-1 times, the baseliner too (it is
    needed for training only).
    """
    return _traced(cfg)[0]


def weight_bytes_by_part(cfg: RamvoConfig) -> dict[str, int]:
    """Bytes of parameters read by one deterministic forward of one pair, per part.

    Every call of a convolution, linear layer or LSTM cell reads its weights
    once: T times per pair for the glimpse network and the core. At batch 1
    these products are matrix-vector products, so this traffic, not the
    arithmetic, bounds their speed once the weights outgrow the caches.
    """
    return _traced(cfg)[1]


def weight_bytes_per_pair(cfg: RamvoConfig) -> int:
    """Bytes of weights one batch-1 inference reads (the baseliner left out, as in :func:`macs_per_pair`).

    DeepVO reads each of its weights once per pair (one LSTM step).
    """
    if cfg.model == "deepvo":
        from ramvo.baselines.deepvo import deepvo_param_count

        return 4 * deepvo_param_count(cfg, uncertainty=cfg.uncertainty)
    parts = weight_bytes_by_part(cfg)
    return sum(v for k, v in parts.items() if k != "baseliner")


def macs_per_pair(cfg: RamvoConfig) -> int:
    """Inference multiply-accumulates per image pair: glimpse, core, locator and regressor."""
    if cfg.model == "deepvo":
        from ramvo.baselines.deepvo import deepvo_macs

        return deepvo_macs(cfg, uncertainty=cfg.uncertainty)
    parts = macs_by_part(cfg)
    return sum(v for k, v in parts.items() if k != "baseliner")


def data_fraction(cfg: RamvoConfig) -> float:
    """Fraction of the input pixels the glimpses read: T * scales * patch^2 / (H * W).

    0.0569 for 8 glimpses of 3 x 32 x 32 on 1200 x 360 (the paper's 5.7 %).
    """
    if cfg.model == "deepvo":
        return 1.0
    return cfg.glimpses * cfg.scales * cfg.patch * cfg.patch / (cfg.height * cfg.width)


__all__ = ["param_counts", "macs_by_part", "macs_per_pair", "weight_bytes_by_part", "weight_bytes_per_pair",
           "data_fraction"]
