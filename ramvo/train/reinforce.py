"""REINFORCE with a learned baseline for the locator (paper eq. 1).

The reward of a sample is ``R = 1 / (1 + L)`` with ``L`` its supervised loss,
detached. Every action of an episode (the T-1 locations chosen by the policy)
receives the same return ``R``; the baseline ``b_t`` is predicted by the
baseliner from the detached core state.

    loss_reinforce = -mean_i sum_t log pi(l_t^i | h_t^i) * (R^i - b_t^i).detach()
    loss_baseline  =  mean_i,t (b_t^i - R^i)^2

The log-probabilities are those of the *sampled, detached* locations, so the
gradient of ``loss_reinforce`` reaches the locator only; the baseliner sees a
detached state, so ``loss_baseline`` reaches the baseliner only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class ReinforceLosses:
    reinforce: Tensor  # scalar
    baseline: Tensor  # scalar
    advantage_mean: float


def reward_from_loss(per_sample_loss: Tensor) -> Tensor:
    """``R = 1 / (1 + L)`` per sample, detached. ``[B] -> [B]``."""
    return (1.0 / (1.0 + per_sample_loss.detach())).detach()


def leave_one_out(reward: Tensor, rollouts: int) -> Tensor:
    """Advantages ``[N]`` of ``N = B K`` rewards, K rollouts per pair in consecutive rows:
    each reward minus the mean reward of the pair's other K-1 rollouts.

    The pair's difficulty (the same for its K rollouts) cancels, what remains is
    how much better this rollout looked than the others at the same pair.
    """
    if rollouts < 2:
        raise ValueError("a leave-one-out baseline needs at least 2 rollouts per pair")
    r = reward.detach().reshape(-1, rollouts)
    others = (r.sum(dim=1, keepdim=True) - r) / (rollouts - 1)
    return (r - others).reshape(-1)


def normalise(adv: Tensor) -> Tensor:
    """``adv / std(adv)`` (unit size, sign and zero kept; unchanged when constant)."""
    if adv.numel() < 2:
        return adv
    return adv / (adv.std() + 1e-8)


def reinforce_losses(log_probs: Tensor, baselines: Tensor, reward: Tensor,
                     advantage: Tensor | None = None) -> ReinforceLosses:
    """REINFORCE and baseline losses.

    Args:
        log_probs: ``[B, A]`` log-probabilities of the taken actions (grad to the locator).
        baselines: ``[B, A]`` predicted returns (grad to the baseliner).
        reward: ``[B]`` detached rewards.
        advantage: ``[B]`` the advantage of each episode (e.g. :func:`leave_one_out`);
            None: ``R - b_t`` per action, the critic's baseline.
    """
    if log_probs.numel() == 0:
        zero = reward.new_zeros(())
        return ReinforceLosses(zero, zero, 0.0)
    target = reward.detach()[:, None].expand_as(baselines)
    if advantage is None:
        advantage = (target - baselines.detach())
    else:
        advantage = advantage.detach()[:, None].expand_as(baselines)
    loss_reinforce = -(log_probs * advantage).sum(dim=1).mean()
    loss_baseline = torch.nn.functional.mse_loss(baselines, target)
    return ReinforceLosses(loss_reinforce, loss_baseline, float(advantage.mean().detach()))
