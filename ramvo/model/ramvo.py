"""RAM-VO: the assembled recurrent attention model for visual odometry.

One forward pass over an image pair ``[B, 2, H, W]`` (frames t and t+1,
z-scored) takes T glimpses:

    h_{-1} = 0
    for t = 0 .. T-1:
        l_t ~ Locator(h_{t-1}, t)         Gaussian policy on the detached state, for t >= 1
                                          (and t = 0 with first_location="policy"); else the
                                          first location (random, centre) or a fixed one;
                                          with road_glimpse the last looks at ROAD_POINT
        b_t = Baseliner(h_{t-1})          state value of each policy step
        g_t = Glimpse(pair, l_t)          what (3 scales) * where (l_t)
        h_t = Core(g_t, h_{t-1})          2 stacked LSTMs
    pose = Regressor(h_{T-1})             (roll, pitch, yaw, x, y, z)

Each pair can be looked at by K rollouts in one pass (``rollouts``: K rows per
pair, the images never copied), and :meth:`RamVO.infer`, the prediction every
engine runs, averages the poses of ``predict_rollouts`` sampled rollouts whose
draws are fixed by ``predict_seed``: the model predicts as it was trained.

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
from ramvo.model.base import RamvoOutput, VOModel, trace_cost
from ramvo.model.core import Core
from ramvo.model.glimpse import GlimpseNetwork
from ramvo.model.locator import Baseliner, Locator, gaussian_log_prob
from ramvo.model.regressor import Regressor


def halton(index: int, base: int) -> float:
    """The ``index``-th element (from 1) of the van der Corput sequence in ``base``, in (0, 1)."""
    result, f = 0.0, 1.0
    while index > 0:
        f /= base
        result += f * (index % base)
        index //= base
    return result


SPREAD_BOX = (0.8, 0.55)
"""Half-extent (x, y) of the spread layout: every point keeps its 64 px patch inside a
1200 x 360 image (and the 128 px patch within about 16 px of it)."""


ROAD_POINT = (0.0, 0.64)
"""Where a road glimpse looks (``road_glimpse``), in location units: the bottom centre of the
frame, the 128 px patch of a 360 px high frame ending at its bottom edge (the road 5-15 m
ahead of a car-mounted camera)."""


def spread_layout(glimpses: int) -> torch.Tensor:
    """``[T, 2]`` the spread layout: Halton points (bases 2, 3) 1..T scaled into :data:`SPREAD_BOX`.

    The first point is (0, -0.18), just above the centre; the others fill the box evenly.
    """
    bx, by = SPREAD_BOX
    return torch.tensor([[bx * (2 * halton(t, 2) - 1), by * (2 * halton(t, 3) - 1)]
                         for t in range(1, glimpses + 1)])


class PolicyNoise(NamedTuple):
    """The random draws of one forward pass, one row per rollout: glimpse t of row n uses
    ``uniform[n, t]`` (uniform locations) and ``normal[n, t]`` (Gaussian policy noise)."""

    uniform: torch.Tensor
    """``[N, T, 2]`` in [-1, 1]."""
    normal: torch.Tensor
    """``[N, T, 2]`` standard normal."""


class RamVO(VOModel):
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
        layout = spread_layout(cfg.glimpses)
        if cfg.road_glimpse:  # the last point is the road's (its anchor is never read)
            layout[-1] = torch.tensor(ROAD_POINT)
        self.locator = Locator(cfg.hidden, cfg.std_init, cfg.std_min, cfg.std_max,
                               anchors=layout if cfg.anchored else None)
        self.baseliner = Baseliner(cfg.hidden)
        self.regressor = Regressor(cfg.hidden)
        # deterministic stand-in for the random policy: row t is l_t (t >= 1), a Halton point
        spread = [[2 * halton(t, 2) - 1, 2 * halton(t, 3) - 1] for t in range(cfg.glimpses)]
        self.register_buffer("spread", torch.tensor(spread), persistent=False)  # [T, 2]
        self.register_buffer("layout", layout, persistent=False)  # [T, 2] the "spread" policy
        self.policy_first = cfg.policy == "learned" and cfg.first_location == "policy"
        """Whether the learned policy also places the first glimpse (from the empty state)."""
        self.first_action = 0 if self.policy_first else 1
        """Glimpse index of the first policy action."""
        self.road_step = cfg.glimpses - 1 if cfg.road_glimpse else -1
        """Glimpse index of the road glimpse (``road_glimpse``), else -1."""
        self._prediction_draws()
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
    def draw_noise(self, rows: int, generator: torch.Generator | None = None,
                   device: torch.device | str = "cpu") -> PolicyNoise:
        """Fresh :class:`PolicyNoise` for ``rows`` rollouts (from ``generator``)."""
        T = self.cfg.glimpses
        u = torch.rand(rows, T, 2, generator=generator, device=device) * 2 - 1
        n = torch.randn(rows, T, 2, generator=generator, device=device)
        return PolicyNoise(u, n)

    def _prediction_draws(self) -> None:
        """Draw the ``predict_rollouts`` rows of prediction noise from ``predict_seed`` into the
        (non-persistent) buffers ``predict_uniform`` and ``predict_normal`` ``[K, T, 2]``."""
        g = torch.Generator().manual_seed(int(self.cfg.predict_seed))
        with torch.device("cpu"):
            noise = self.draw_noise(max(1, self.cfg.predict_rollouts), g)
        device = self.layout.device  # the model's (meta while costs are counted)
        self.register_buffer("predict_uniform", noise.uniform.to(device), persistent=False)
        self.register_buffer("predict_normal", noise.normal.to(device), persistent=False)

    def set_prediction(self, rollouts: int | None = None, seed: int | None = None) -> RamVO:
        """Change how :meth:`infer` predicts (``predict_rollouts``, ``predict_seed``); in place."""
        changes = {k: v for k, v in (("predict_rollouts", rollouts), ("predict_seed", seed)) if v is not None}
        if changes:
            self.cfg = self.cfg.replace(**changes)
            self._prediction_draws()
        return self

    def _fixed_location(self, t: int, rows: int, like: torch.Tensor, noise: PolicyNoise | None
                        ) -> torch.Tensor:
        """l_t ``[N, 2]`` where no learned policy chooses it (``noise`` None: deterministic)."""
        cfg = self.cfg
        first = t == 0
        kind = cfg.first_location if first else cfg.policy
        if self.road_step == t:
            kind = "spread"  # the road point, the last of the layout
        if kind == "center":
            return like.new_zeros(rows, 2)
        if kind == "random":
            if noise is None:  # the centre for a first glimpse, else a fixed spread of points
                return like.new_zeros(rows, 2) if first else self.spread[t].to(like.dtype).expand(rows, 2)
            return noise.uniform[:, t].to(like.dtype)
        # the spread layout ("policy" for the first glimpse of the spread policy)
        point = self.layout[t].to(like.dtype).expand(rows, 2)
        if noise is None:
            return point
        return point + cfg.std_init * noise.normal[:, t].to(like.dtype)

    # ---- forward ------------------------------------------------------------
    def _check_input(self, pair: torch.Tensor) -> None:
        H, W = self.cfg.height, self.cfg.width
        if pair.dim() != 4 or tuple(pair.shape[1:]) != (2, H, W):
            raise ModelError(f"RamVO expects image pairs [B, 2, {H}, {W}], got "
                             f"{list(pair.shape)}; stack frames t and t+1 and resize them to "
                             f"the config's height x width")

    def forward(self, pair: torch.Tensor, deterministic: bool = False,
                generator: torch.Generator | None = None, rollouts: int = 1,
                noise: PolicyNoise | None = None) -> RamvoOutput:
        """Predict the relative pose of each image pair ``[B, 2, H, W]``.

        ``rollouts`` K: each pair is looked at K times, rows ``b K .. b K + K - 1`` of
        every output belonging to pair ``b`` (N = K B rows). ``noise`` gives the draws
        (``[N, T, 2]`` each), else they are drawn from ``generator`` (on the input's
        device). ``deterministic=True`` removes every random choice: the learned
        policy takes its means, a "random" first location becomes the centre, the
        "random" policy looks at a fixed spread of points and the "spread" policy at its
        layout, so inference is repeatable (and exportable).
        """
        cfg = self.cfg
        if not torch.jit.is_tracing():  # shapes are symbolic while exporting
            self._check_input(pair)
        B = pair.shape[0]
        N = B * rollouts
        learned = cfg.policy == "learned"
        state = self.core.initial_state(pair.new_zeros(N, 1))
        if deterministic:
            noise = None
        elif noise is None:
            noise = self.draw_noise(N, generator, pair.device)
        h = state[1][0]  # the empty top state [N, H]
        locations, actions, log_probs, baselines, states, means, stds = [], [], [], [], [], [], []
        tops: list[torch.Tensor] = []  # the top states before the last glimpse (deep supervision)
        steps = self.training and cfg.step_loss > 0
        for t in range(cfg.glimpses):
            if steps and t > 0:
                tops.append(h)
            if learned and (t > 0 or self.policy_first) and t != self.road_step:
                s = h.detach()
                mean, std = self.locator(s, t)  # [N, 2], [N, 2]
                if noise is None:
                    a = mean.detach()
                else:
                    a = mean.detach() + std.detach() * noise.normal[:, t].to(pair.dtype)
                log_probs.append(gaussian_log_prob(a, mean, std))
                baselines.append(self.baseliner(s))
                actions.append(a)
                states.append(s)
                means.append(mean)
                stds.append(std)
                l = a.clamp(-1.0, 1.0)
            else:
                l = self._fixed_location(t, N, pair, noise)
            locations.append(l)
            g = self.glimpse.look(pair, l)  # [N, 512]
            h, state = self.core(g, state)  # [N, H]
        pose = self.regressor(h)  # [N, 6]

        def stack(xs: list[torch.Tensor], *shape: int) -> torch.Tensor:
            return torch.stack(xs, dim=1) if xs else pair.new_zeros(N, 0, *shape)

        return RamvoOutput(
            pose=pose,
            locations=torch.stack(locations, dim=1),
            actions=stack(actions, 2),
            log_probs=stack(log_probs),
            baselines=stack(baselines),
            states=stack(states, cfg.hidden),
            means=stack(means, 2),
            stds=stack(stds, 2),
            step_poses=(self.regressor(torch.cat(tops)).reshape(len(tops), N, 6).transpose(0, 1)
                        if tops else pair.new_zeros(N, 0, 6)),
        )

    def infer(self, pair: torch.Tensor) -> RamvoOutput:
        """Prediction as the model was trained: ``pose [B, 6]`` the mean of ``predict_rollouts``
        sampled rollouts of each pair (draws fixed by ``predict_seed``, the same for every
        pair); ``locations [B, K T, 2]`` every glimpse of the K rollouts. With
        ``predict_rollouts=0``, the deterministic policy (:meth:`forward` with
        ``deterministic=True``)."""
        K = self.cfg.predict_rollouts
        if K == 0:
            return self(pair, deterministic=True)
        B = pair.shape[0]
        noise = PolicyNoise(self.predict_uniform.to(pair.dtype).repeat(B, 1, 1),
                            self.predict_normal.to(pair.dtype).repeat(B, 1, 1))
        out = self(pair, rollouts=K, noise=noise)
        T = self.cfg.glimpses
        pose = out.pose.reshape(B, K, 6).mean(dim=1) if K > 1 else out.pose
        return out._replace(pose=pose, locations=out.locations.reshape(B, K * T, 2))

    # ---- for the trainer ----------------------------------------------------
    def action_steps(self, actions: int) -> torch.Tensor:
        """``[A]`` the glimpse index of each of ``actions`` policy actions."""
        return torch.arange(self.first_action, self.first_action + actions)

    def evaluate_policy(self, states: torch.Tensor, actions: torch.Tensor,
                        steps: torch.Tensor | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Re-evaluate stored ``states [N, H]`` and ``actions [N, 2]`` (taken at glimpse
        ``steps [N]``) under the current policy.

        Returns ``log_prob [N]``, ``entropy [N]`` and the critic's ``value [N]`` (for PPO).
        """
        mean, std = self.locator(states, steps)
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

    # ---- cost (see VOModel) -----------------------------------------------
    PARTS = ("glimpse", "core", "locator", "baseliner", "regressor")
    whole_image = False

    @classmethod
    def cost_by_part(cls, cfg: RamvoConfig) -> tuple[dict[str, int], dict[str, int]]:
        """Multiply-accumulates and weight bytes of one batch-1 :meth:`infer`, per part
        (:data:`PARTS`), traced on a model built on the ``meta`` device."""
        with torch.device("meta"):
            model = cls(cfg)
        pair = torch.zeros(1, 2, cfg.height, cfg.width, device="meta")
        return trace_cost(model, cls.PARTS, lambda: model.infer(pair))

    @classmethod
    def param_counts(cls, cfg: RamvoConfig) -> dict[str, int]:
        with torch.device("meta"):
            model = cls(cfg)
        return {"params": model.paper_param_count(), "params_total": model.total_param_count()}

    @classmethod
    def macs_per_pair(cls, cfg: RamvoConfig) -> int:
        macs, _ = cls.cost_by_part(cfg)
        return sum(v for k, v in macs.items() if k != "baseliner")

    @classmethod
    def weight_bytes_per_pair(cls, cfg: RamvoConfig) -> int:
        _, weights = cls.cost_by_part(cfg)
        return sum(v for k, v in weights.items() if k != "baseliner")

    @classmethod
    def data_fraction(cls, cfg: RamvoConfig) -> float:
        """T * scales * patch^2 / (H * W): 0.0569 for 8 glimpses of 3 x 32 x 32 on 1200 x 360
        (the paper's 5.7 %)."""
        return cfg.glimpses * cfg.scales * cfg.patch * cfg.patch / (cfg.height * cfg.width)


__all__ = ["RamVO", "RamvoOutput"]
