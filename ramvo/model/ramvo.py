"""RAM-VO: the assembled recurrent attention model for visual odometry.

One forward pass over an image pair ``[B, 2, H, W]`` (frames t and t+1,
z-scored) takes T glimpses:

    l_0                      first location (random or centre)
    for t = 0 .. T-1:
        g_t = Glimpse(pair, l_t)          what (3 scales) * where (l_t)
        h_t = Core(g_t, h_{t-1})          2 stacked LSTMs
        if t < T-1:
            l_{t+1} ~ Locator(h_t)        Gaussian policy on the detached state
            b_t     = Baseliner(h_t)      state value on the detached state
    pose = Regressor(h_{T-1})             (roll, pitch, yaw, x, y, z)

The locations fed to the sensor are detached, and the locator and baseliner
read detached states: the supervised loss on ``pose`` trains only the glimpse
network, the core and the regressor, and the RL losses on ``log_probs`` and
``baselines`` train only the locator and the baseliner.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn as nn

from ramvo.configs import RamvoConfig
from ramvo.errors import ModelError
from ramvo.model.core import Core
from ramvo.model.glimpse import GlimpseNetwork
from ramvo.model.locator import Baseliner, Locator, gaussian_log_prob
from ramvo.model.regressor import Regressor


class RamvoOutput(NamedTuple):
    """What one forward pass returns (T glimpses, A = T-1 policy actions, or 0).

    A is 0 when T = 1 or when the policy is not "learned".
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
    """``[B, A, H]`` the detached top-LSTM states h_0 .. h_{T-2} that produced each action."""
    means: torch.Tensor
    """``[B, A, 2]`` policy means."""
    stds: torch.Tensor
    """``[B, A, 2]`` policy standard deviations."""


def halton(index: int, base: int) -> float:
    """The ``index``-th element (from 1) of the van der Corput sequence in ``base``, in (0, 1)."""
    result, f = 0.0, 1.0
    while index > 0:
        f /= base
        result += f * (index % base)
        index //= base
    return result


class RamVO(nn.Module):
    """The RAM-VO model built from a :class:`RamvoConfig`.

    Parts, named after the paper: ``glimpse`` (sensor + 3 CNN pipelines +
    where-encoder), ``core`` (2 LSTMs), ``locator``, ``baseliner`` and
    ``regressor``.
    """

    def __init__(self, cfg: RamvoConfig) -> None:
        super().__init__()
        if cfg.model != "ramvo":
            raise ModelError(f"RamVO cannot build model {cfg.model!r}; "
                             "use a config with model=ramvo")
        self.cfg = cfg
        self.glimpse = GlimpseNetwork(cfg.patch, cfg.scales, norm=cfg.glimpse_norm)
        self.core = Core(self.glimpse.out_features, cfg.hidden)
        self.locator = Locator(cfg.hidden, cfg.std_init, cfg.std_min, cfg.std_max)
        self.baseliner = Baseliner(cfg.hidden)
        self.regressor = Regressor(cfg.hidden)
        # deterministic stand-in for the random policy: row t is l_t (t >= 1), a Halton point
        spread = [[2 * halton(t, 2) - 1, 2 * halton(t, 3) - 1] for t in range(cfg.glimpses)]
        self.register_buffer("spread", torch.tensor(spread), persistent=False)  # [T, 2]
        if cfg.init == "he":
            self._he_init()
        # the patch CNNs keep their weights channels-last, like their activations
        # (PatchEncoder.forward); after the init, so the initial values do not change
        self.glimpse.encoders.to(memory_format=torch.channels_last)

    def _he_init(self) -> None:
        """Kaiming-normal weights and zero biases for every conv and linear layer.

        Exceptions: the last "where" layer has bias 1, so g = what * where starts
        as the "what" vector modulated around 1 by the location (with a zero
        bias, where(0) = 0 would blank every glimpse at the centre); the LSTMs
        keep their orthogonal init and the policy heads their small one.
        """
        for module in self.modules():
            if isinstance(module, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_normal_(module.weight, nonlinearity="relu")
                nn.init.zeros_(module.bias)
        nn.init.ones_(self.glimpse.where[-1].bias)
        self.locator.reset_heads()

    # ---- locations ----------------------------------------------------------
    def _uniform(self, like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """``[B, 2]`` uniform in [-1, 1]^2."""
        u = torch.rand(like.shape[0], 2, generator=generator, device=like.device, dtype=like.dtype)
        return u * 2 - 1

    def _first_location(self, like: torch.Tensor, deterministic: bool,
                        generator: torch.Generator | None) -> torch.Tensor:
        """l_0 ``[B, 2]``: uniform when first_location is "random" (the centre if deterministic)."""
        if self.cfg.first_location == "random" and not deterministic:
            return self._uniform(like, generator)
        return like.new_zeros(like.shape[0], 2)

    def _fixed_location(self, t: int, like: torch.Tensor, deterministic: bool,
                        generator: torch.Generator | None) -> torch.Tensor:
        """l_t ``[B, 2]`` for the "random" and "center" policies."""
        if self.cfg.policy == "center":
            return like.new_zeros(like.shape[0], 2)
        if deterministic:
            return self.spread[t].to(like.dtype).expand(like.shape[0], 2)
        return self._uniform(like, generator)

    # ---- forward ------------------------------------------------------------
    def _check_input(self, pair: torch.Tensor) -> None:
        H, W = self.cfg.height, self.cfg.width
        if pair.dim() != 4 or tuple(pair.shape[1:]) != (2, H, W):
            raise ModelError(f"RamVO expects image pairs [B, 2, {H}, {W}], got "
                             f"{list(pair.shape)}; stack frames t and t+1 and resize them to "
                             f"the config's height x width")

    def forward(self, pair: torch.Tensor, deterministic: bool = False,
                generator: torch.Generator | None = None) -> RamvoOutput:
        """Predict the relative pose of each image pair ``[B, 2, H, W]``.

        ``deterministic=True`` removes every random choice: the learned policy
        takes its means, a "random" first location becomes the centre and the
        "random" policy looks at a fixed spread of points, so inference is
        repeatable (and exportable). ``generator`` (on the input's device)
        drives every random draw otherwise.
        """
        cfg = self.cfg
        if not torch.jit.is_tracing():  # shapes are symbolic while exporting
            self._check_input(pair)
        B = pair.shape[0]
        learned = cfg.policy == "learned"
        state = self.core.initial_state(pair)

        l = self._first_location(pair, deterministic, generator)
        locations, actions, log_probs, baselines, states, means, stds = [l], [], [], [], [], [], []
        for t in range(cfg.glimpses):
            g = self.glimpse.look(pair, l)  # [B, 512]
            h, state = self.core(g, state)  # [B, H]
            if t == cfg.glimpses - 1:
                break
            if learned:
                s = h.detach()
                mean, std = self.locator(s)  # [B, 2], [B, 2]
                if deterministic:
                    a = mean.detach()
                else:
                    noise = torch.randn(B, 2, generator=generator, device=pair.device,
                                        dtype=pair.dtype)
                    a = mean.detach() + std.detach() * noise
                log_probs.append(gaussian_log_prob(a, mean, std))
                baselines.append(self.baseliner(s))
                actions.append(a)
                states.append(s)
                means.append(mean)
                stds.append(std)
                l = a.clamp(-1.0, 1.0)
            else:
                l = self._fixed_location(t + 1, pair, deterministic, generator)
            locations.append(l)
        pose = self.regressor(h)  # [B, 6]

        def stack(xs: list[torch.Tensor], *shape: int) -> torch.Tensor:
            return torch.stack(xs, dim=1) if xs else pair.new_zeros(B, 0, *shape)

        return RamvoOutput(
            pose=pose,
            locations=torch.stack(locations, dim=1),
            actions=stack(actions, 2),
            log_probs=stack(log_probs),
            baselines=stack(baselines),
            states=stack(states, cfg.hidden),
            means=stack(means, 2),
            stds=stack(stds, 2),
        )

    # ---- for the trainer ----------------------------------------------------
    def evaluate_policy(self, states: torch.Tensor, actions: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Re-evaluate stored ``states [N, H]`` and ``actions [N, 2]`` under the current policy.

        Returns ``log_prob [N]``, ``entropy [N]`` and the critic's ``value [N]`` (for PPO).
        """
        mean, std = self.locator(states)
        entropy = (0.5 + 0.5 * torch.log(2 * torch.pi * std * std)).sum(-1)
        return gaussian_log_prob(actions, mean, std), entropy, self.baseliner(states)

    def supervised_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by the pose loss: glimpse network, core, regressor."""
        return [p for m in (self.glimpse, self.core, self.regressor) for p in m.parameters()]

    def policy_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by reinforcement learning: locator and baseliner."""
        return [p for m in (self.locator, self.baseliner) for p in m.parameters()]

    def paper_param_count(self) -> int:
        """Parameters the paper counts: glimpse network + core + regressor."""
        return sum(p.numel() for p in self.supervised_parameters())

    def total_param_count(self) -> int:
        """Every parameter, locator and baseliner included."""
        return sum(p.numel() for p in self.parameters())


__all__ = ["RamVO", "RamvoOutput"]
