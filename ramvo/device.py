"""The torch device a command runs on: one check shared by training, prediction and the plots."""

from __future__ import annotations

import torch

from .errors import RamvoError

__all__ = ["resolve_device"]


def resolve_device(name: str | torch.device, error: type[RamvoError] = RamvoError) -> torch.device:
    """``"auto"`` (CUDA when there is a GPU, else the CPU), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
    as a :class:`torch.device`; ``error`` (one line) for an unknown name or a missing GPU."""
    if str(name) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise error(f"unknown device {name!r}; use auto, cpu or cuda") from None
    if device.type not in ("cpu", "cuda"):
        raise error(f"unknown device {name!r}; use auto, cpu or cuda")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise error("--device cuda asked but no CUDA GPU is available; use --device cpu or auto")
    return device
