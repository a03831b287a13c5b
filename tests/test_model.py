"""The RAM-VO model: glimpse sensor, shapes, parameter counts, gradient flow, policies."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from ramvo.configs import get_config
from ramvo.errors import ConfigError, ModelError
from ramvo.model.cost import data_fraction, macs_by_part, macs_per_pair, param_counts
from ramvo.model.factory import build_model
from ramvo.model.glimpse import GlimpseSensor, location_to_pixels, pixels_to_location
from ramvo.model.ramvo import ROAD_POINT, RamVO


def small(name: str = "glimpses-4", *overrides: str):
    """A preset shrunk to a tiny image and core, for fast tests."""
    return get_config(name, ["height=48", "width=80", "hidden=32", *overrides])


# ---- glimpse sensor ----------------------------------------------------------

def naive_patch(image: np.ndarray, col: int, row: int, size: int) -> np.ndarray:
    """The ``size`` x ``size`` patch of ``image [C, H, W]`` whose centre pixel is (col, row).

    Rows row - size/2 .. row + size/2 - 1 (same for columns); zero outside the image.
    """
    C, H, W = image.shape
    out = np.zeros((C, size, size), dtype=image.dtype)
    top, left = row - size // 2, col - size // 2
    for i in range(size):
        r = top + i
        if not 0 <= r < H:
            continue
        for j in range(size):
            c = left + j
            if 0 <= c < W:
                out[:, i, j] = image[:, r, c]
    return out


def naive_centre(x: float, y: float, H: int, W: int) -> tuple[int, int]:
    return round((x + 1) / 2 * (W - 1)), round((y + 1) / 2 * (H - 1))


def test_location_to_pixels_maps_edges_and_centre():
    l = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [1.0, -1.0]])
    px = location_to_pixels(l, 360, 1200, round=True)
    assert px.tolist() == [[0, 0], [1199, 359], [600, 180], [1199, 0]]  # (1199/2 = 599.5 -> 600)
    assert np.array_equal(location_to_pixels(l.numpy(), 360, 1200, round=True), px.numpy())
    exact = location_to_pixels(l, 360, 1200)
    assert torch.allclose(pixels_to_location(exact, 360, 1200), l)
    assert np.allclose(pixels_to_location(exact.numpy(), 360, 1200), l.numpy())


def test_sensor_matches_naive_crop_with_borders_and_corners():
    H, W = 70, 150
    g = torch.Generator().manual_seed(0)
    pair = torch.randn(1, 2, H, W, generator=g)
    corners = [[-1, -1], [1, -1], [-1, 1], [1, 1], [0, 0], [1, 0], [0, -1], [-0.9, 0.95]]
    l = torch.cat([torch.tensor(corners, dtype=torch.float32),
                   torch.rand(8, 2, generator=g) * 2 - 1])
    batch = pair.expand(len(l), -1, -1, -1)
    sensor = GlimpseSensor(patch=32, scales=3)
    patches = sensor(batch, l)
    assert patches.shape == (len(l), 3, 2, 32, 32)
    image = pair[0].numpy()
    for b, (x, y) in enumerate(l.tolist()):
        col, row = naive_centre(x, y, H, W)
        for k, size in enumerate((32, 64, 128)):
            crop = naive_patch(image, col, row, size)
            f = size // 32  # manual average pooling by f x f blocks
            pooled = crop.reshape(2, 32, f, 32, f).mean(axis=(2, 4))
            np.testing.assert_allclose(patches[b, k].numpy(), pooled, atol=1e-5,
                                       err_msg=f"location {x, y}, scale {size}")


def test_sensor_finest_scale_is_exact_pixels_and_outside_is_zero():
    H, W = 40, 60
    pair = torch.arange(2 * H * W, dtype=torch.float32).reshape(1, 2, H, W) + 1
    patches = GlimpseSensor(32, 3)(pair, torch.tensor([[-1.0, -1.0]]))
    fine = patches[0, 0]  # centre pixel (0, 0) sits at patch index (16, 16)
    assert torch.equal(fine[:, 16:, 16:], pair[0, :, :16, :16])
    assert (fine[:, :16, :] == 0).all() and (fine[:, :, :16] == 0).all()


def test_sensor_gradient_flows_to_pixels_only_inside_patch():
    pair = torch.zeros(1, 2, 40, 60, requires_grad=True)
    GlimpseSensor(8, 1)(pair, torch.tensor([[0.0, 0.0]])).sum().backward()
    assert pair.grad.sum().item() == 2 * 8 * 8


# ---- shapes and policies -----------------------------------------------------

@pytest.mark.parametrize("name, T, A", [
    ("glimpses-4", 4, 3), ("random-8", 8, 0), ("center-1", 1, 0), ("random-1", 1, 0),
    ("ppo-256", 8, 7),
])
def test_output_shapes(name, T, A):
    cfg = small(name)
    out = RamVO(cfg)(torch.randn(2, 2, cfg.height, cfg.width))
    assert out.pose.shape == (2, 6)
    assert out.locations.shape == (2, T, 2)
    assert out.actions.shape == out.means.shape == out.stds.shape == (2, A, 2)
    assert out.log_probs.shape == out.baselines.shape == (2, A)
    assert out.states.shape == (2, A, cfg.hidden)
    assert (out.locations.abs() <= 1).all()
    assert torch.isfinite(out.pose).all()


def test_full_resolution_batch_of_two():
    cfg = get_config("ppo-256")
    out = RamVO(cfg)(torch.randn(2, 2, 360, 1200))
    assert out.pose.shape == (2, 6) and out.locations.shape == (2, 8, 2)


def test_wrong_input_shape_is_a_model_error():
    cfg = small()
    model = RamVO(cfg)
    with pytest.raises(ModelError, match=r"\[B, 2, 48, 80\]"):
        model(torch.randn(1, 2, 50, 80))
    with pytest.raises(ModelError):
        model(torch.randn(1, 3, 48, 80))


def test_learned_policy_outputs_are_consistent():
    cfg = small("glimpses-4")
    model = RamVO(cfg)
    out = model(torch.randn(3, 2, cfg.height, cfg.width), generator=torch.Generator().manual_seed(1))
    assert torch.equal(out.locations[:, 1:], out.actions.clamp(-1, 1))
    assert torch.allclose(out.stds, torch.full_like(out.stds, cfg.std_init), atol=0.02)
    assert ((out.stds > cfg.std_min) & (out.stds < cfg.std_max)).all()
    states, actions = out.states.reshape(-1, cfg.hidden), out.actions.reshape(-1, 2)
    dist = model.locator.distribution(states)
    assert dist.batch_shape == (9,) and dist.event_shape == (2,)
    torch.testing.assert_close(dist.log_prob(actions), out.log_probs.reshape(-1))
    log_prob, entropy, value = model.evaluate_policy(states, actions)
    torch.testing.assert_close(log_prob, out.log_probs.reshape(-1))
    torch.testing.assert_close(entropy, dist.entropy())
    torch.testing.assert_close(value, out.baselines.reshape(-1))


def test_deterministic_mode_is_repeatable_and_depends_on_input():
    for name in ("glimpses-4", "random-8", "center-1"):
        cfg = small(name)
        model = RamVO(cfg).eval()
        x = torch.randn(2, 2, cfg.height, cfg.width)
        a, b = model(x, deterministic=True), model(x, deterministic=True)
        assert torch.equal(a.pose, b.pose) and torch.equal(a.locations, b.locations)
        assert torch.equal(a.locations[:, 0], torch.zeros(2, 2))  # l_0 at the centre
        other = model(torch.randn(2, 2, cfg.height, cfg.width), deterministic=True)
        assert not torch.allclose(a.pose, other.pose), name  # not a constant function


def test_deterministic_random_policy_still_spreads_its_glimpses():
    cfg = small("random-8")
    locations = RamVO(cfg)(torch.randn(1, 2, cfg.height, cfg.width), deterministic=True).locations
    assert locations[0].unique(dim=0).shape[0] == 8


def test_generator_makes_sampling_repeatable():
    cfg = small("glimpses-4")
    model = RamVO(cfg)
    x = torch.randn(2, 2, cfg.height, cfg.width)
    a = model(x, generator=torch.Generator().manual_seed(5))
    b = model(x, generator=torch.Generator().manual_seed(5))
    c = model(x, generator=torch.Generator().manual_seed(6))
    assert torch.equal(a.locations, b.locations) and torch.equal(a.pose, b.pose)
    assert not torch.equal(a.locations, c.locations)


def test_random_policy_covers_the_image():
    cfg = small("random-8", "hidden=8")
    with torch.no_grad():
        out = RamVO(cfg)(torch.zeros(64, 2, cfg.height, cfg.width),
                         generator=torch.Generator().manual_seed(0))
    locs = out.locations.reshape(-1, 2)  # 512 locations
    assert (locs.min(0).values < -0.95).all() and (locs.max(0).values > 0.95).all()
    hist, _, _ = np.histogram2d(locs[:, 0].numpy(), locs[:, 1].numpy(), bins=4, range=[[-1, 1]] * 2)
    assert (hist > 10).all()  # every cell of a 4x4 grid is visited


def test_center_policy_always_looks_at_the_centre():
    cfg = small("center-1", "glimpses=3")
    out = RamVO(cfg)(torch.randn(2, 2, cfg.height, cfg.width))
    assert torch.equal(out.locations, torch.zeros(2, 3, 2))


@pytest.mark.parametrize("name", ["anchored-256", "glimpses-4", "random-8", "spread-8"])
def test_road_glimpse_is_the_last_and_no_policy_action(name):
    base = small(name)
    cfg = base.replace(road_glimpse=True)
    pair = torch.randn(3, 2, cfg.height, cfg.width)
    torch.manual_seed(0)
    model = RamVO(cfg).eval()
    out = model(pair, deterministic=True)
    road = torch.tensor(ROAD_POINT)
    assert torch.allclose(out.locations[:, -1], road.expand(3, 2))
    assert not torch.allclose(out.locations[:, :-1], road.expand(3, cfg.glimpses - 1, 2))
    plain = RamVO(base)(pair, deterministic=True)
    assert out.actions.shape[1] == max(0, plain.actions.shape[1] - 1)  # the road is no action
    assert out.log_probs.shape == out.actions.shape[:2]
    model.train()
    sampled = model(pair, generator=torch.Generator().manual_seed(1)).locations[:, -1]
    jitter = (sampled - road).abs()
    assert 0 < jitter.max() < 6 * cfg.std_init  # jittered like the spread layout in training
    assert torch.allclose(model.infer(pair).locations[:, -1], sampled.new_tensor(ROAD_POINT).expand(3, 2),
                          atol=6 * cfg.std_init)


def test_road_glimpse_needs_a_policy_glimpse_to_learn():
    with pytest.raises(ConfigError, match="road_glimpse"):
        small("anchored-256", "glimpses=1", "road_glimpse=true")
    with pytest.raises(ConfigError, match="road_glimpse"):
        get_config("deepvo-small", ["road_glimpse=true"])
    assert small("random-8", "glimpses=1", "road_glimpse=true").road_glimpse  # the road alone


# ---- gradient isolation ------------------------------------------------------

def _grads(module: torch.nn.Module) -> list[torch.Tensor | None]:
    return [p.grad for p in module.parameters()]


def _silent(grads: list[torch.Tensor | None]) -> bool:
    return all(g is None or not g.any() for g in grads)


def _alive(grads: list[torch.Tensor | None]) -> bool:
    return any(g is not None and g.any() for g in grads)


def test_supervised_loss_does_not_reach_the_policy():
    cfg = small("glimpses-4")
    model = RamVO(cfg)
    out = model(torch.randn(2, 2, cfg.height, cfg.width))
    torch.nn.functional.mse_loss(out.pose, torch.randn(2, 6)).backward()
    assert _silent(_grads(model.locator)) and _silent(_grads(model.baseliner))
    for part in (model.glimpse, model.core, model.regressor):
        assert _alive(_grads(part))


def test_rl_losses_do_not_reach_the_supervised_part():
    cfg = small("glimpses-4")
    model = RamVO(cfg)
    out = model(torch.randn(2, 2, cfg.height, cfg.width))
    (-(out.log_probs.sum()) + out.baselines.pow(2).sum()).backward()
    for part in (model.glimpse, model.core, model.regressor):
        assert _silent(_grads(part))
    assert _alive(_grads(model.locator)) and _alive(_grads(model.baseliner))


def test_parameter_groups_partition_the_model():
    model = RamVO(small())
    sup, pol = model.supervised_parameters(), model.policy_parameters()
    assert {id(p) for p in sup}.isdisjoint(id(p) for p in pol)
    assert len(sup) + len(pol) == len(list(model.parameters()))
    assert {id(p) for p in pol} == {id(p) for p in model.locator.parameters()} | {
        id(p) for p in model.baseliner.parameters()}


# ---- cost --------------------------------------------------------------------

@pytest.mark.parametrize("hidden, ours, paper", [
    (256, 2_965_254, 2.92e6), (512, 5_918_470, 5.84e6), (1024, 16_543_494, 16.54e6),
])
def test_parameter_counts_match_the_paper(hidden, ours, paper):
    counts = param_counts(get_config("ppo-1024", [f"hidden={hidden}"]))
    assert counts["params"] == ours
    assert abs(counts["params"] - paper) / paper < 0.02
    assert counts["params_total"] > counts["params"]


def test_param_counts_agree_with_a_real_model():
    cfg = get_config("ppo-256")
    model = RamVO(cfg)
    assert param_counts(cfg) == {"params": model.paper_param_count(),
                                 "params_total": model.total_param_count()}


def _conv_macs(channels, strides, k, side=32):
    macs = 0
    for c_in, c_out, s in zip(channels[:-1], channels[1:], strides):
        side = (side - 1) // s + 1
        macs += side * side * c_out * c_in * k * k
    return macs


def test_macs_follow_the_architecture():
    cfg = get_config("glimpses-8")
    parts = macs_by_part(cfg)
    p1 = _conv_macs([2, 32, 32, 64, 64, 128, 128], [1, 1, 2, 1, 2, 2], 3) + 2048 * 256
    p23 = _conv_macs([2, 32, 32, 64, 64], [1, 2, 2, 2], 5) + 1024 * 128
    where = 2 * 256 + 256 * 512
    assert parts["glimpse"] == 8 * (p1 + 2 * p23 + where)
    assert parts["core"] == 8 * 4 * 1024 * ((512 + 1024) + (1024 + 1024))
    assert parts["regressor"] == 1024 * 256 + 2 * (256 * 32 + 32 * 3)
    assert parts["locator"] == 7 * (1024 * 256 + 256 * 32 + 2 * 32 * 2)
    assert macs_per_pair(cfg) == sum(parts.values()) - parts["baseliner"]
    assert macs_per_pair(get_config("center-1")) < macs_per_pair(cfg)


def test_data_fraction():
    assert data_fraction(get_config("glimpses-8")) == pytest.approx(0.0569, abs=5e-5)
    assert data_fraction(get_config("glimpses-4")) == pytest.approx(0.0569 / 2, abs=5e-5)


# ---- export ------------------------------------------------------------------

def test_deterministic_forward_exports_to_onnx():
    import warnings

    ort = pytest.importorskip("onnxruntime")
    cfg = small("glimpses-4", "hidden=16")
    model = RamVO(cfg).eval()

    class Deterministic(torch.nn.Module):
        def __init__(self, m: RamVO) -> None:
            super().__init__()
            self.m = m

        def forward(self, pair: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            out = self.m(pair, deterministic=True)
            return out.pose, out.locations

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Deterministic(model), (torch.randn(1, 2, cfg.height, cfg.width),), buf,
                          dynamo=False, input_names=["pair"], output_names=["pose", "locations"],
                          dynamic_axes={"pair": {0: "batch"}})
    session = ort.InferenceSession(buf.getvalue())
    x = torch.randn(3, 2, cfg.height, cfg.width)
    pose, locations = session.run(None, {"pair": x.numpy()})
    with torch.no_grad():
        ref = model(x, deterministic=True)
    np.testing.assert_allclose(pose, ref.pose.numpy(), atol=1e-5)
    np.testing.assert_allclose(locations, ref.locations.numpy(), atol=1e-5)


def test_fused_coarse_encoders_give_the_same_outputs():
    """GlimpseNetwork.fuse runs P2 and P3 as one grouped stack: same outputs, same weights on disk."""
    from ramvo.model.glimpse import GroupedEncoders
    from ramvo.model.inference import fused

    cfg = get_config("ppo-256", ["height=96", "width=320", "glimpses=3"])
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    twin = fused(model)
    assert isinstance(twin.glimpse.coarse, GroupedEncoders) and model.glimpse.coarse is None
    assert twin.state_dict().keys() == model.state_dict().keys()
    pair = torch.randn(3, 2, 96, 320)
    with torch.inference_mode():
        a, b = model(pair, deterministic=True), twin(pair, deterministic=True)
    assert torch.allclose(a.pose, b.pose, atol=1e-5) and torch.equal(a.locations.round(decimals=4), b.locations.round(decimals=4))
    patches = torch.randn(2, 2, 2, 32, 32)
    with torch.inference_mode():
        sep = torch.cat([enc(patches[:, k]) for k, enc in enumerate(model.glimpse.encoders[1:])], dim=1)
        assert torch.allclose(twin.glimpse.coarse(patches), sep, atol=1e-5)
    assert twin.glimpse.unfuse().coarse is None
    with pytest.raises(ValueError, match="same architecture"):
        GroupedEncoders(list(model.glimpse.encoders))  # P1 differs from P2, P3


# ---- deep supervision (step_loss) --------------------------------------------

def test_step_loss_reads_the_state_after_every_glimpse_but_the_last_in_training_only() -> None:
    from ramvo.train.step import HybridStep

    torch.manual_seed(0)
    cfg = small("random-8", "glimpses=4", "step_loss=0.5")
    model = build_model(cfg)
    pair = torch.randn(3, 2, 48, 80)
    model.train()
    out = model(pair, rollouts=2)
    assert out.step_poses.shape == (6, 3, 6)
    # the last step's pose is what the regressor reads at the end; the step poses are the earlier ones
    assert not torch.allclose(out.step_poses[:, -1], out.pose)
    model.eval()
    with torch.no_grad():
        assert model(pair).step_poses.shape == (3, 0, 6)
        plain = build_model(small("random-8", "glimpses=4"))
        plain.load_state_dict(model.state_dict())
        plain.eval()
        assert torch.equal(plain.infer(pair).pose, model.infer(pair).pose)  # prediction unchanged
    model.train()
    logs = HybridStep(model, cfg)(pair, torch.randn(3, 6), rl_on=False)
    assert logs["loss_steps"] > 0
    assert "loss_steps" not in HybridStep(plain.train(), plain.cfg)(pair, torch.randn(3, 6), rl_on=False)


def test_step_loss_adds_its_term_to_the_supervised_gradient() -> None:
    from ramvo.train.step import HybridStep

    grads = {}
    for w in (0.0, 1.0):
        torch.manual_seed(0)
        cfg = small("random-8", "glimpses=4", f"step_loss={w}", "grad_clip=0")
        model = build_model(cfg).train()
        step = HybridStep(model, cfg)
        torch.manual_seed(1)
        pair, target = torch.randn(4, 2, 48, 80), torch.randn(4, 6)
        step.opt_sup.step = lambda *a, **k: None  # keep the weights: only the gradients are compared
        step(pair, target, rl_on=False)
        grads[w] = torch.cat([p.grad.flatten() for p in model.regressor.parameters()])
    assert not torch.allclose(grads[0.0], grads[1.0])
