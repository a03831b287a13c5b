"""REINFORCE and PPO objectives on hand-made cases."""

import math

import pytest
import torch

from ramvo.train.ppo import PPOMemory, normalise_advantages, ppo_losses, ppo_refine
from ramvo.train.reinforce import reinforce_losses, reward_from_loss


def test_reward_is_one_over_one_plus_loss_and_detached():
    loss = torch.tensor([0.0, 1.0, 3.0], requires_grad=True)
    r = reward_from_loss(loss)
    assert torch.allclose(r, torch.tensor([1.0, 0.5, 0.25]))
    assert not r.requires_grad


def test_ppo_clipped_surrogate_hand_case():
    old = torch.zeros(2)
    new = torch.log(torch.tensor([1.5, 0.5]))
    adv = torch.tensor([1.0, -1.0])
    out = ppo_losses(new, old, adv, values=torch.zeros(2), returns=torch.ones(2), entropy=torch.zeros(2), clip=0.2)
    # sample 1: min(1.5*1, 1.2*1) = 1.2 ; sample 2: min(0.5*-1, 0.8*-1) = -0.8
    assert float(out.policy) == pytest.approx(-(1.2 - 0.8) / 2)
    assert float(out.clip_fraction) == pytest.approx(1.0)
    assert float(out.value) == pytest.approx(1.0)


def test_ppo_gradient_vanishes_outside_trust_region():
    new = torch.log(torch.tensor([1.5])).requires_grad_(True)
    out = ppo_losses(new, torch.zeros(1), torch.tensor([1.0]), torch.zeros(1), torch.zeros(1), torch.zeros(1), 0.2)
    out.policy.backward()
    assert new.grad is not None and float(new.grad.abs()) == 0.0  # clipped: no push beyond 1 + eps
    inside = torch.log(torch.tensor([1.1])).requires_grad_(True)
    ppo_losses(inside, torch.zeros(1), torch.tensor([1.0]), torch.zeros(1), torch.zeros(1), torch.zeros(1), 0.2).policy.backward()
    assert float(inside.grad) == pytest.approx(-1.1)


def test_reinforce_advantage_uses_detached_baseline():
    logp = torch.tensor([[-1.0, -2.0]], requires_grad=True)
    base = torch.tensor([[0.2, 0.4]], requires_grad=True)
    reward = torch.tensor([0.5])
    out = reinforce_losses(logp, base, reward)
    # -(sum_t logp_t * (R - b_t)) = -(-1*0.3 + -2*0.1) = 0.5
    assert float(out.reinforce.detach()) == pytest.approx(0.5)
    out.reinforce.backward(retain_graph=True)
    assert base.grad is None  # the advantage does not train the baseline
    assert torch.allclose(logp.grad, -torch.tensor([[0.3, 0.1]]))
    out.baseline.backward()
    assert torch.allclose(base.grad, torch.tensor([[(0.2 - 0.5), (0.4 - 0.5)]]))  # d/db mean((b-R)^2)


def test_ppo_memory_keeps_capacity_and_flattens():
    mem = PPOMemory(capacity=2)
    for k in range(3):
        mem.add(torch.full((4, 3, 5), float(k)), torch.zeros(4, 3, 2), torch.zeros(4, 3), torch.zeros(4, 3), torch.ones(4))
    t = mem.tensors()
    assert t["states"].shape == (24, 5) and len(mem) == 24
    assert set(t["states"][:, 0].tolist()) == {1.0, 2.0}  # the oldest batch was dropped
    restored = PPOMemory()
    restored.load_state_dict(mem.state_dict())
    assert torch.equal(restored.tensors()["states"], t["states"])


def test_ppo_refine_raises_probability_of_good_actions():
    torch.manual_seed(0)
    mean = torch.nn.Parameter(torch.zeros(2))

    def dist(states):
        return torch.distributions.Independent(torch.distributions.Normal(mean.expand(len(states), 2), 0.3), 1)

    def evaluate(states, actions, steps):
        d = dist(states)
        return d.log_prob(actions), d.entropy(), torch.zeros(len(states))

    actions = torch.tensor([[0.5, 0.5], [-0.5, -0.5]])
    mem = PPOMemory()
    old = dist(torch.zeros(2, 1)).log_prob(actions).detach()
    mem.add(torch.zeros(2, 1, 1), actions[:, None], old[:, None], torch.zeros(2, 1), torch.tensor([1.0, 0.0]))
    opt = torch.optim.Adam([mean], lr=0.01)
    logs = ppo_refine(mem, evaluate, opt, updates=20, clip=0.2)
    assert set(logs) == {"ppo_policy", "ppo_value", "ppo_entropy", "ppo_clip_fraction"}
    assert all(isinstance(v, float) for v in logs.values())
    moved = mean.detach()
    assert float(moved[0]) > 0.05 and float(moved[1]) > 0.05  # moved toward the rewarded action
    assert math.isfinite(float(moved.sum()))
    assert torch.allclose(normalise_advantages(torch.tensor([1.0, 3.0])), torch.tensor([-0.7071, 0.7071]), atol=1e-4)
