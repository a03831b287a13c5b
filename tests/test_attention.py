"""The policy learns where to look, and prediction samples it as it was trained.

A task where the right place to look is known: in every pair only one half of
the image carries the target (frame t+1 is frame t plus the target there), the
other half is fresh noise. A policy that does not move its glimpse into the
informative half fails the test.
"""

from __future__ import annotations

import pytest
import torch

from ramvo.configs import get_config
from ramvo.model.ramvo import PolicyNoise, RamVO, spread_layout
from ramvo.train.reinforce import leave_one_out
from ramvo.train.step import HybridStep

H, W = 48, 96


def _half_pairs(batch: int, side: str, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    a = torch.randn(batch, H, W, generator=g)
    b = torch.randn(batch, H, W, generator=g)
    d = torch.randn(batch, generator=g)
    half = slice(W // 2, W) if side == "right" else slice(0, W // 2)
    b[:, :, half] = a[:, :, half] + d[:, None, None]
    target = torch.zeros(batch, 6)
    target[:, 2] = d
    return torch.stack([a, b], 1), target


@pytest.mark.parametrize("side, rl", [("right", "ppo"), ("left", "reinforce")])
def test_the_policy_moves_to_the_region_that_carries_the_motion(side: str, rl: str):
    torch.manual_seed(0)
    cfg = get_config("ppo-256", [
        "hidden=32", "glimpses=1", "first_location=policy", "anchored=true", f"rl={rl}", "patch=8",
        "scales=1", f"height={H}", f"width={W}", "rollouts=4", "batch_size=16", "lr=1e-3",
        "rl_lr=3e-3", "std_init=0.2", "std_min=0.05", "std_max=0.5", "ppo_updates=4"])
    model = RamVO(cfg)
    step = HybridStep(model, cfg)
    start = float(model.locator.anchors()[0, 0])
    g = torch.Generator().manual_seed(1)
    for _ in range(80):
        logs = step(*_half_pairs(16, side, g), rl_on=True)
    x = float(model.locator.anchors()[0, 0])
    sign = 1 if side == "right" else -1
    # the whole 8 px patch inside the informative half: |x| > 8 / 96
    assert abs(start) < 0.05 and sign * x > 0.1, (start, x)
    assert logs["loss"] < 0.2  # and looking there, the regressor reads the target
    assert logs["reward_std_within"] > 0 and "advantage_std" in logs


def test_leave_one_out_removes_the_pair_from_the_advantage():
    reward = torch.tensor([0.1, 0.3, 0.2, 0.9, 0.7, 0.8])  # 2 pairs x 3 rollouts
    adv = leave_one_out(reward, 3)
    torch.testing.assert_close(adv, torch.tensor([-0.15, 0.15, 0.0, 0.15, -0.15, 0.0]))
    torch.testing.assert_close(leave_one_out(reward + torch.tensor([5.0] * 3 + [0.0] * 3), 3), adv)
    with pytest.raises(ValueError):
        leave_one_out(reward, 1)


def _model(*extra: str) -> RamVO:
    torch.manual_seed(0)
    return RamVO(get_config("ppo-256", ["hidden=16", "height=64", "width=160", "glimpses=3", *extra])).eval()


def test_rollouts_look_at_their_own_pair():
    model = _model("first_location=policy", "anchored=true")
    pair = torch.randn(2, 2, 64, 160)
    noise = model.draw_noise(6, torch.Generator().manual_seed(3))
    with torch.no_grad():
        together = model(pair, rollouts=3, noise=noise)
        apart = model(pair.repeat_interleave(3, 0), noise=noise)
    assert together.pose.shape == (6, 6) and together.actions.shape == (6, 3, 2)
    torch.testing.assert_close(together.pose, apart.pose)
    torch.testing.assert_close(together.locations, apart.locations)


def test_anchored_policy_starts_on_the_spread_layout():
    model = _model("first_location=policy", "anchored=true")
    layout = spread_layout(3)
    torch.testing.assert_close(model.locator.anchors(), layout, atol=1e-6, rtol=0)
    with torch.no_grad():
        out = model(torch.randn(2, 2, 64, 160), deterministic=True)
    assert out.log_probs.shape == (2, 3)  # the first glimpse is an action too
    torch.testing.assert_close(out.locations, layout.expand(2, 3, 2), atol=0.05, rtol=0)
    assert model.action_steps(3).tolist() == [0, 1, 2]
    steps = torch.tensor([0, 2])
    log_prob, _, _ = model.evaluate_policy(out.states[:, 0], out.actions[:, 0], steps)
    assert log_prob.shape == (2,)


def test_spread_policy_looks_at_its_layout():
    model = _model("policy=spread", "first_location=policy", "rl=none")
    with torch.no_grad():
        det = model(torch.randn(1, 2, 64, 160), deterministic=True)
        sampled = model(torch.randn(1, 2, 64, 160), generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(det.locations[0], spread_layout(3))
    assert not torch.allclose(sampled.locations[0], spread_layout(3))  # jittered in training
    assert det.actions.shape == (1, 0, 2)


@pytest.mark.parametrize("k", [0, 1, 3])
def test_infer_averages_seeded_rollouts_and_repeats(k: int):
    model = _model("first_location=random").set_prediction(rollouts=k, seed=5)
    pair = torch.randn(2, 2, 64, 160)
    with torch.no_grad():
        a, b = model.infer(pair), model.infer(pair)
        single = model.infer(pair[1:])
    torch.testing.assert_close(a.pose, b.pose)
    torch.testing.assert_close(single.pose, a.pose[1:], atol=1e-5, rtol=0)  # the same draws for every pair
    assert a.pose.shape == (2, 6) and a.locations.shape == (2, max(k, 1) * 3, 2)
    with torch.no_grad():
        if k == 0:
            torch.testing.assert_close(a.pose, model(pair, deterministic=True).pose)
        else:
            noise = PolicyNoise(model.predict_uniform.repeat(2, 1, 1), model.predict_normal.repeat(2, 1, 1))
            rows = model(pair, rollouts=k, noise=noise).pose.reshape(2, k, 6)
            torch.testing.assert_close(a.pose, rows.mean(1))
            other = model.set_prediction(seed=6).infer(pair)
            assert not torch.allclose(other.pose, a.pose)

