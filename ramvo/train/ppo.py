"""PPO for the locator: clipped surrogate, replay memory, 20:1 refinement.

After each supervised update the trainer stores the batch's detached core
states, the actions taken, their log-probabilities under the sampling policy,
the critic's values and the rewards in a :class:`PPOMemory`. The policy
(locator) and critic (baseliner) are then refined ``ppo_updates`` times on the
memory with

    ratio   = exp(log pi_new(a|s) - log pi_old(a|s))
    A       = normalise(R - V_old(s)), or the stored advantage (e.g. leave-one-out over
              several rollouts of a pair) scaled to unit size
    L_clip  = -mean(min(ratio * A, clip(ratio, 1-eps, 1+eps) * A))
    L_value = mean((V(s) - R)^2)
    loss    = L_clip + value_coef * L_value - entropy_coef * entropy

which only reads the locator and baseliner, so refinement is cheap: no image,
glimpse or LSTM is recomputed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import torch
from torch import Tensor

from .reinforce import normalise


@dataclass
class PPOMemory:
    """Replay memory of the last ``capacity`` supervised batches (flattened over actions).

    Shapes after :meth:`add`: ``states [N, H]``, ``actions [N, 2]``, ``steps [N]`` (glimpse
    index), ``old_log_probs [N]``, ``values [N]``, ``rewards [N]`` and ``advantages [N]``
    (NaN where none was given) with N = batch x actions.
    """

    capacity: int = 1
    batches: list[dict[str, Tensor]] = field(default_factory=list)

    def add(self, states: Tensor, actions: Tensor, old_log_probs: Tensor, values: Tensor, reward: Tensor,
            steps: Tensor | None = None, advantage: Tensor | None = None) -> None:
        """Store one batch: ``states [B,A,H]``, ``actions [B,A,2]``, ``old_log_probs [B,A]``,
        ``values [B,A]``, ``reward [B]``, the glimpse index ``steps [A]`` of each action
        (default 1..A) and the episodes' ``advantage [B]`` (default: none, R - V is used)."""
        b, a = old_log_probs.shape
        if steps is None:
            steps = torch.arange(1, a + 1)
        adv = (torch.full((b,), float("nan")) if advantage is None else advantage.detach().float().cpu())
        self.batches.append(
            {
                "states": states.detach().reshape(b * a, -1).clone(),
                "actions": actions.detach().reshape(b * a, -1).clone(),
                "steps": steps.to(states.device)[None, :].expand(b, a).reshape(-1).clone(),
                "old_log_probs": old_log_probs.detach().reshape(-1).clone(),
                "values": values.detach().reshape(-1).clone(),
                "rewards": reward.detach()[:, None].expand(b, a).reshape(-1).clone(),
                "advantages": adv.to(states.device)[:, None].expand(b, a).reshape(-1).clone(),
            }
        )
        del self.batches[: max(0, len(self.batches) - self.capacity)]

    def __len__(self) -> int:
        return sum(int(b["rewards"].numel()) for b in self.batches)

    def tensors(self) -> dict[str, Tensor]:
        out = {}
        for k in ("states", "actions", "old_log_probs", "values", "rewards", "steps", "advantages"):
            parts = []
            for b in self.batches:
                if k in b:
                    parts.append(b[k])
                elif k == "steps":  # saved before steps were stored: only an unanchored policy,
                    parts.append(torch.ones(b["rewards"].numel(), dtype=torch.long))  # which ignores them
                else:
                    parts.append(torch.full_like(b["rewards"], float("nan")))
            out[k] = torch.cat(parts)
        return out

    def state_dict(self) -> dict:
        return {"capacity": self.capacity, "batches": [dict(b) for b in self.batches]}

    def load_state_dict(self, state: dict) -> None:
        self.capacity = int(state["capacity"])
        self.batches = [dict(b) for b in state["batches"]]


@dataclass
class PPOLosses:
    policy: Tensor
    value: Tensor
    entropy: Tensor
    clip_fraction: Tensor
    """Fraction of ratios outside [1 - clip, 1 + clip] (a 0-d tensor, no gradient)."""


def ppo_losses(
    new_log_probs: Tensor,
    old_log_probs: Tensor,
    advantages: Tensor,
    values: Tensor,
    returns: Tensor,
    entropy: Tensor,
    clip: float = 0.2,
) -> PPOLosses:
    """The clipped surrogate, value and entropy terms. All inputs ``[N]``."""
    ratio = torch.exp(new_log_probs - old_log_probs.detach())
    adv = advantages.detach()
    surrogate = torch.min(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv)
    clipped = ((ratio - 1.0).abs() > clip).float().mean()
    return PPOLosses(
        policy=-surrogate.mean(),
        value=torch.nn.functional.mse_loss(values, returns.detach()),
        entropy=entropy.mean(),
        clip_fraction=clipped.detach(),
    )


def normalise_advantages(adv: Tensor) -> Tensor:
    if adv.numel() < 2:
        return adv
    return (adv - adv.mean()) / (adv.std() + 1e-8)


def ppo_refine(
    memory: PPOMemory,
    evaluate: Callable[[Tensor, Tensor, Tensor], tuple[Tensor, Tensor, Tensor]],
    optimizer: torch.optim.Optimizer,
    updates: int,
    clip: float = 0.2,
    value_coef: float = 0.5,
    entropy_coef: float = 0.0,
    grad_hook: Callable[[], None] | None = None,
    max_grad_norm: float = 0.0,
    parameters: list[torch.nn.Parameter] | None = None,
) -> dict[str, float]:
    """Run ``updates`` PPO steps on the memory; return the mean of the logged terms.

    ``evaluate(states, actions, steps)`` returns, under the current policy and critic,
    ``(log_prob [N], entropy [N], value [N])`` (e.g.
    :meth:`ramvo.model.ramvo.RamVO.evaluate_policy`, closed-form Gaussian terms:
    no distribution object is built per update). ``grad_hook`` is called after
    each backward (all-reduce in distributed runs). The logged terms are summed
    as tensors and read once at the end.
    """
    if len(memory) == 0 or updates <= 0:
        return {}
    m = memory.tensors()
    stored = m["advantages"]
    if bool(torch.isnan(stored).any()):
        advantages = normalise_advantages(m["rewards"] - m["values"])
    else:  # leave-one-out advantages: already centred per pair, scaled to unit size here
        advantages = normalise(stored)
    sums = torch.zeros(4)
    for _ in range(updates):
        new_log_probs, entropy, values = evaluate(m["states"], m["actions"], m["steps"])
        losses = ppo_losses(new_log_probs, m["old_log_probs"], advantages, values, m["rewards"], entropy, clip)
        loss = losses.policy + value_coef * losses.value - entropy_coef * losses.entropy
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if grad_hook is not None:
            grad_hook()
        if max_grad_norm > 0 and parameters:
            torch.nn.utils.clip_grad_norm_(parameters, max_grad_norm, foreach=True)
        optimizer.step()
        sums += torch.stack([losses.policy.detach(), losses.value.detach(), losses.entropy.detach(),
                             losses.clip_fraction])
    means = (sums / updates).tolist()
    return dict(zip(("ppo_policy", "ppo_value", "ppo_entropy", "ppo_clip_fraction"), means))
