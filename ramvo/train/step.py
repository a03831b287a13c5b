"""One hybrid RAM-VO update: the supervised step and the locator's RL step.

Shared by the trainer and by ``ramvo bench`` (which times exactly this), so
both run the same code:

1. forward with a stochastic policy, ``rollouts`` K rollouts of each pair (under bfloat16
   autocast where ``precision`` is "bf16", or "auto" on a CPU with native bfloat16, its
   outputs cast back to float32); per-rollout ``L = MSE(xyz) + k MSE(rpy)`` and reward
   ``R = 1 / (1 + L)`` (detached); a model with the ESP-VO head trains on the Gaussian NLL
   instead (the logged ``loss`` stays the MSE);
   with K >= 2 each rollout's advantage is its reward minus the mean of the pair's other
   rollouts (leave-one-out), scaled to unit size;
2. one backward of ``L.mean()`` plus, with ``window_loss``, that weight times the loss of each
   window's summed motion (the batch is whole windows of consecutive pairs), plus, with REINFORCE switched on, the
   REINFORCE and baseline losses (the detached states and locations keep the
   graphs apart); gradient clipping of both parameter groups;
3. the supervised Adam step, then the policy Adam step (REINFORCE) or the
   batch stored in the PPO memory and ``ppo_updates`` refinement steps (PPO).

Two optimizers: ``opt_sup`` (glimpse network, core, regressor; ``lr``) and
``opt_rl`` (locator at ``rl_lr``, baseliner/critic at ``lr``).
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from typing import Any, Callable, ContextManager, NamedTuple

import torch
from torch import Tensor

from ..configs import RamvoConfig
from ..device import training_precision
from ..model.inference import has_uncertainty_head
from .losses import gaussian_nll, supervised_loss, window_loss
from .ppo import PPOMemory, ppo_refine
from .reinforce import leave_one_out, normalise, reinforce_losses, reward_from_loss


def rollouts_of(cfg: Any) -> int:
    """Rollouts per training pair: the config's for RAM-VO, 1 for a model without attention."""
    return int(getattr(cfg, "rollouts", 1)) if getattr(cfg, "model", "") == "ramvo" else 1


class TrainOutput(NamedTuple):
    """What one training forward gives the update: tensors only (DDP finds them in a tuple).

    Shapes for ``B`` pairs, ``K`` rollouts a pair and ``T`` glimpses (``B K`` rows where a
    field is per rollout); a field a model does not have is an empty tensor.
    """

    pose: Tensor
    """``[B K, 6]`` the normalised relative pose of each rollout."""
    log_probs: Tensor
    """``[B K, T]`` log-probability of each glimpse location drawn (RAM-VO's policy)."""
    baselines: Tensor
    """``[B K, T]`` the baseliner's value estimates."""
    states: Tensor
    """``[B K, T, H]`` the core's states the locator acted on (PPO's memory)."""
    actions: Tensor
    """``[B K, T, 2]`` the locations drawn."""
    stds: Tensor
    """``[B K, T, 2]`` the policy's standard deviations."""
    log_var: Tensor
    """``[B, 6]`` ESP-VO's predicted log-variance (models with ``uncertain``), else empty."""
    means: Tensor
    """``[B K, T, 2]`` the policy's means."""
    step_poses: Tensor
    """``[B K, T-1, 6]`` the pose read after each earlier glimpse (``step_loss``), else empty."""


class _Forward(torch.nn.Module):
    """Wraps the model so that DDP sees a :class:`TrainOutput` (a tuple of tensors)."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model = model
        self.uncertain = has_uncertainty_head(model)
        self.rollouts = rollouts_of(getattr(model, "cfg", None))

    def forward(self, pair: Tensor) -> TrainOutput:
        if self.uncertain:
            out, log_var = self.model.forward_uncertain(pair)
        elif self.rollouts > 1:
            out = self.model(pair, rollouts=self.rollouts)
            log_var = out.pose.new_zeros(0)
        else:
            out = self.model(pair)
            log_var = out.pose.new_zeros(0)
        return TrainOutput(out.pose, out.log_probs, out.baselines, out.states, out.actions, out.stds, log_var,
                           out.means, out.step_poses)


def _default_fail(what: str) -> Exception:
    return FloatingPointError(f"non-finite {what}")


class HybridStep:
    """The optimizers, the PPO memory and one update of a model (see the module docstring).

    ``forward`` defaults to the model itself (wrapped to return a tuple); the
    trainer passes its DDP-wrapped forward. ``grad_hook`` runs after each PPO
    backward (gradient all-reduce in distributed runs). ``fail(what)`` builds the
    exception raised on a non-finite loss; ``guard()`` wraps the calls whose
    distributions reject NaN parameters.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        cfg: RamvoConfig,
        forward: Callable[[Tensor], TrainOutput] | None = None,
        grad_hook: Callable[[], None] | None = None,
        fail: Callable[[str], Exception] = _default_fail,
        guard: Callable[[], ContextManager[Any]] = nullcontext,
    ) -> None:
        self.model, self.cfg = model, cfg
        self.forward = forward if forward is not None else _Forward(model)
        self.grad_hook, self.fail, self.guard = grad_hook, fail, guard
        self.sup_params = list(model.supervised_parameters())
        self.pol_params = list(model.policy_parameters())
        self.rollouts = rollouts_of(cfg)
        if cfg.weight_decay > 0:
            self.opt_sup: torch.optim.Optimizer = torch.optim.AdamW(
                self.sup_params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        else:
            self.opt_sup = torch.optim.Adam(self.sup_params, lr=cfg.lr)
        groups = []
        locator = [p for n, p in model.named_parameters() if n.startswith("locator.")]
        baseliner = [p for n, p in model.named_parameters() if n.startswith("baseliner.")]
        if locator:
            groups.append({"params": locator, "lr": cfg.rl_lr})
        if baseliner:
            groups.append({"params": baseliner, "lr": cfg.lr})
        self.opt_rl = torch.optim.Adam(groups) if groups else None
        self.memory = PPOMemory(capacity=max(1, cfg.ppo_memory))

    def _autocast(self, pair: Tensor) -> ContextManager[Any]:
        if training_precision(self.cfg.precision, pair.device) == "bf16":
            return torch.autocast(pair.device.type, dtype=torch.bfloat16)
        return nullcontext()

    def __call__(self, pair: Tensor, target: Tensor, rl_on: bool) -> dict[str, float]:
        """One update on ``pair [B,2,H,W]``, ``target [B,6]``; ``rl_on``: train the policy too.

        Returns the logged terms (loss, loss_trans, loss_rot, reward, policy_std,
        and the RL losses when they ran).
        """
        cfg = self.cfg
        with self.guard(), self._autocast(pair):
            out = TrainOutput(*(o.float() for o in self.forward(pair)))
        pose, log_probs, baselines, states, actions, stds, log_var, means, step_poses = out
        K = self.rollouts
        pair_target = target
        if K > 1:
            target = target.repeat_interleave(K, dim=0)
        per_sample, l_trans, l_rot = supervised_loss(pose, target, cfg.rot_weight)
        reward = reward_from_loss(per_sample)
        advantage = leave_one_out(reward, K) if K > 1 else None
        logs: dict[str, float] = {}
        if log_var.numel() > 0:  # ESP-VO: the Gaussian NLL trains the pose and its variance
            loss_sup = gaussian_nll(pose, log_var, target).mean()
            logs["nll"] = float(loss_sup.detach())
            logs["log_var"] = float(log_var.mean().detach())
        else:
            loss_sup = per_sample.mean()
        rl_on = rl_on and log_probs.numel() > 0 and self.opt_rl is not None
        total = loss_sup
        if step_poses.numel() > 0:  # deep supervision: the pose read after every earlier glimpse
            steps = step_poses.shape[1]
            step_sample, _, _ = supervised_loss(step_poses.reshape(-1, 6),
                                                target.repeat_interleave(steps, dim=0), cfg.rot_weight)
            loss_steps = step_sample.mean()
            total = total + cfg.step_loss * loss_steps
            logs["loss_steps"] = float(loss_steps.detach())
        if cfg.window_loss > 0:  # the summed motion of each window (rollouts averaged per pair)
            per_pair = pose.reshape(-1, K, 6).mean(dim=1) if K > 1 else pose
            loss_window = window_loss(per_pair, pair_target, cfg.window, cfg.rot_weight).mean()
            total = total + cfg.window_loss * loss_window
            logs["loss_window"] = float(loss_window.detach())
        if rl_on and cfg.rl == "reinforce":
            adv = normalise(advantage) if advantage is not None else None
            rl = reinforce_losses(log_probs, baselines, reward, adv)
            total = total + rl.reinforce + rl.baseline
            logs.update(loss_reinforce=float(rl.reinforce.detach()), loss_baseline=float(rl.baseline.detach()))
        elif log_probs.numel() > 0:
            # keep the locator/baseliner in the graph (DDP) without changing them
            total = total + 0.0 * (log_probs.sum() + baselines.sum())
        if not torch.isfinite(loss_sup):
            raise self.fail(f"loss ({float(loss_sup.detach())})")
        if not torch.isfinite(total):
            raise self.fail(f"policy loss ({float(total.detach())})")
        self.opt_sup.zero_grad(set_to_none=True)
        if self.opt_rl is not None:
            self.opt_rl.zero_grad(set_to_none=True)
        total.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.sup_params, cfg.grad_clip)
            if self.pol_params:
                torch.nn.utils.clip_grad_norm_(self.pol_params, cfg.grad_clip)
        self.opt_sup.step()
        if rl_on and cfg.rl == "reinforce":
            self.opt_rl.step()
        if rl_on and cfg.rl == "ppo":
            model = self.model
            steps = model.action_steps(log_probs.shape[1]) if hasattr(model, "action_steps") else None
            self.memory.add(states, actions, log_probs.detach(), baselines.detach(), reward,
                            steps=steps, advantage=advantage)
            with self.guard():
                ppo_logs = ppo_refine(
                    self.memory,
                    model.evaluate_policy,
                    self.opt_rl,
                    cfg.ppo_updates,
                    clip=cfg.ppo_clip,
                    entropy_coef=cfg.entropy_coef,
                    grad_hook=self.grad_hook,
                    max_grad_norm=cfg.grad_clip,
                    parameters=self.pol_params,
                )
            bad = sorted(k for k, v in ppo_logs.items() if isinstance(v, float) and not math.isfinite(v))
            if bad:
                raise self.fail(f"PPO {', '.join(bad)}")
            logs.update(ppo_logs)
        logs.update(
            loss=float(per_sample.mean().detach()),
            loss_trans=float(l_trans.mean().detach()),
            loss_rot=float(l_rot.mean().detach()),
            reward=float(reward.mean()),
        )
        if stds.numel() > 0:
            logs["policy_std"] = float(stds.mean().detach())
            logs.update(policy_diagnostics(reward, baselines, means, advantage, K))
        return logs


def policy_diagnostics(reward: Tensor, baselines: Tensor, means: Tensor, advantage: Tensor | None,
                       rollouts: int) -> dict[str, float]:
    """What shows whether the policy can learn, from one batch (all detached floats).

    - ``reward_std_between``: std over pairs of the pair's mean reward (how hard pairs are);
    - ``reward_std_within``: std of the reward among one pair's rollouts (how much where the
      model looked mattered), averaged over pairs; only with 2 or more rollouts;
    - ``advantage_std``: std of the advantage the policy gradient is weighted by, before any
      scaling (leave-one-out with several rollouts, else R - b);
    - ``critic_corr``: correlation of the critic's values with the rewards;
    - ``policy_mean_spread``: std over rows of the policy means, averaged over glimpses and
      axes: 0 when the policy ignores the state.
    """
    r = reward.detach().float()
    out: dict[str, float] = {}
    if rollouts > 1:
        per_pair = r.reshape(-1, rollouts)
        out["reward_std_within"] = float(per_pair.std(dim=1).mean())
        out["reward_std_between"] = float(per_pair.mean(dim=1).std()) if per_pair.shape[0] > 1 else 0.0
    elif r.numel() > 1:
        out["reward_std_between"] = float(r.std())
    b = baselines.detach().float()
    adv = advantage if advantage is not None else (r[:, None] - b).reshape(-1)
    if adv.numel() > 1:
        out["advantage_std"] = float(adv.std())
    v = b.mean(dim=1)
    if v.numel() > 2 and float(v.std()) > 0 and float(r.std()) > 0:
        out["critic_corr"] = float(torch.corrcoef(torch.stack([v, r]))[0, 1])
    m = means.detach().float()
    if m.shape[0] > 1:
        out["policy_mean_spread"] = float(m.std(dim=0).mean())
    return out
