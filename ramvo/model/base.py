"""What every ramvo model is: the output of a forward pass, and the parameter and cost
methods that :mod:`ramvo.model.cost`, ``ramvo bench`` and the experiments read."""

from __future__ import annotations

from abc import ABCMeta, abstractmethod
from typing import Any, Callable, ClassVar, NamedTuple, Sequence

import torch
import torch.nn as nn

from ..configs import RamvoConfig


class RamvoOutput(NamedTuple):
    """What one forward pass returns (T glimpses, A policy actions).

    A is T-1 for the learned policy (T when it also places the first glimpse,
    ``first_location="policy"``) and 0 for the others.
    """

    pose: torch.Tensor
    """``[B, 6]`` relative pose (roll, pitch, yaw, x, y, z), in the training targets' units."""
    locations: torch.Tensor
    """``[B, T, 2]`` where each glimpse looked, (x, y) in [-1, 1] (l_0 .. l_{T-1})."""
    actions: torch.Tensor
    """``[B, A, 2]`` the policy's samples for l_1 .. l_{T-1}, before clamping to [-1, 1]."""
    log_probs: torch.Tensor
    """``[B, A]`` log pi(action | state); its gradient reaches the locator only."""
    baselines: torch.Tensor
    """``[B, A]`` critic values b_t; their gradient reaches the baseliner only."""
    states: torch.Tensor
    """``[B, A, H]`` the detached top-LSTM states that produced each action (h_0 .. h_{T-2},
    preceded by the empty state when the policy places the first glimpse)."""
    means: torch.Tensor
    """``[B, A, 2]`` policy means."""
    stds: torch.Tensor
    """``[B, A, 2]`` policy standard deviations."""
    step_poses: torch.Tensor
    """``[B, T-1, 6]`` the regressor read after glimpses 1 .. T-1 (training with
    ``step_loss > 0`` only; ``[B, 0, 6]`` otherwise and for whole-image models)."""


class VOModel(nn.Module, metaclass=ABCMeta):
    """Base class of the models a config can name (``cfg.model``): RAM-VO and DeepVO.

    A subclass sets ``cfg``, implements :meth:`forward` and :meth:`infer` (the prediction
    every engine runs) and the cost class methods, which take a config and build nothing
    that holds memory.
    """

    cfg: RamvoConfig
    whole_image: ClassVar[bool] = True
    """Whether one prediction reads every pixel of the pair (a baseline), not a few glimpses."""
    uncertain: bool = False
    """Whether the model also predicts the log-variance of its pose (ESP-VO's head): it then
    answers ``forward_uncertain(pair) -> (output, log_var [B, 6])``."""

    @abstractmethod
    def infer(self, pair: torch.Tensor) -> RamvoOutput:
        """The prediction every engine runs: ``pair [B, 2, H, W]`` -> pose ``[B, 6]`` and glimpses."""

    def supervised_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by the pose loss (all of them, for a model without a policy)."""
        return list(self.parameters())

    def policy_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by reinforcement learning (none, for a model without a policy)."""
        return []

    def paper_param_count(self) -> int:
        """Parameters the paper counts for this model."""
        return self.total_param_count()

    def total_param_count(self) -> int:
        """Every parameter."""
        return sum(p.numel() for p in self.parameters())

    @classmethod
    @abstractmethod
    def param_counts(cls, cfg: RamvoConfig) -> dict[str, int]:
        """``params`` (the paper's count) and ``params_total`` (every parameter) of ``cfg``."""

    @classmethod
    @abstractmethod
    def macs_per_pair(cls, cfg: RamvoConfig) -> int:
        """Multiply-accumulates of one batch-1 prediction of one pair."""

    @classmethod
    @abstractmethod
    def weight_bytes_per_pair(cls, cfg: RamvoConfig) -> int:
        """Bytes of weights one batch-1 prediction reads."""

    @classmethod
    def data_fraction(cls, cfg: RamvoConfig) -> float:
        """Fraction of the input pixels one prediction reads (1 for whole-image models)."""
        return 1.0


def trace_cost(model: nn.Module, parts: Sequence[str], run: Callable[[], Any]
               ) -> tuple[dict[str, int], dict[str, int]]:
    """Multiply-accumulates and weight bytes of ``run()`` per part (submodules of ``model``
    named in ``parts``), counted by forward hooks on every convolution, linear layer and
    LSTM cell call; pooling, normalisation and element-wise operations are not counted.
    Works on a model on the ``meta`` device (no memory, no arithmetic)."""
    macs = dict.fromkeys(parts, 0)
    weights = dict.fromkeys(parts, 0)

    def hook_for(part: str) -> Callable[..., None]:
        def hook(module: nn.Module, inputs: tuple, output: Any) -> None:
            if isinstance(module, nn.Conv2d):
                k = module.kernel_size[0] * module.kernel_size[1]
                macs[part] += output[0].numel() * (module.in_channels // module.groups) * k
            elif isinstance(module, nn.Linear):
                macs[part] += output[0].numel() * module.in_features
            elif isinstance(module, nn.LSTMCell):
                macs[part] += 4 * module.hidden_size * (module.input_size + module.hidden_size)
            weights[part] += sum(p.numel() * p.element_size() for p in module.parameters(recurse=False))
        return hook

    handles = []
    for part in parts:
        for module in getattr(model, part).modules():
            if isinstance(module, (nn.Conv2d, nn.Linear, nn.LSTMCell)):
                handles.append(module.register_forward_hook(hook_for(part)))
    try:
        with torch.no_grad():
            run()
    finally:
        for h in handles:
            h.remove()
    return macs, weights


__all__ = ["RamvoOutput", "VOModel", "trace_cost"]
