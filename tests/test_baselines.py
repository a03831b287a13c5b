"""Baselines: DeepVO (shapes, counts, gradients) and classical monocular VO (geometry, real frames)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn as nn
from conftest import KITTI, needs_kitti

from ramvo.baselines.classical import (
    ClassicalSettings,
    ClassicalVO,
    classical_trajectory,
    estimate_motion,
    gt_step_lengths,
    intrinsics,
    rotation_from_tracks,
)
from ramvo.baselines.constant import zero_motion
from ramvo.configs import RamvoConfig
from ramvo.errors import DataError, ModelError
from ramvo.geometry import matrix_from_euler, relative_poses
from ramvo.metrics import evaluate
from ramvo.model.deepvo import (
    DeepVO,
    deepvo_macs,
    deepvo_param_count,
    encoder_shapes,
)
from ramvo.train.losses import gaussian_nll


def deepvo_config(**changes) -> RamvoConfig:
    """A DeepVO config (small by default: 320 x 96, 32 LSTM units)."""
    fields = dict(name="deepvo-test", model="deepvo", hidden=32, glimpses=1, policy="center",
                  first_location="center", rl="none", height=96, width=320)
    fields.update(changes)
    return RamvoConfig(**fields)


def angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


# ---- DeepVO -----------------------------------------------------------------

def test_encoder_shapes_at_kitti_resolution():
    shapes = encoder_shapes(360, 1200)
    assert shapes[0] == (64, 180, 600)
    assert shapes[-1] == (1024, 6, 19)
    assert encoder_shapes(96, 320)[-1] == (1024, 2, 5)


@pytest.fixture(scope="module")
def small_deepvo() -> DeepVO:
    """DeepVO at 320 x 96 with 32 LSTM units and the uncertainty head, in eval mode."""
    torch.manual_seed(0)
    return DeepVO(deepvo_config(), uncertainty=True).eval()


def test_forward_shapes_and_empty_rl_fields(small_deepvo):
    model = small_deepvo
    with torch.no_grad():
        out = model(torch.randn(3, 2, 96, 320))
    assert out.pose.shape == (3, 6) and torch.isfinite(out.pose).all()
    assert out.locations.shape == (3, 0, 2)
    assert out.actions.shape == (3, 0, 2)
    assert out.log_probs.shape == (3, 0) and out.baselines.shape == (3, 0)
    assert out.states.shape == (3, 0, 32)
    assert out.means.shape == (3, 0, 2) and out.stds.shape == (3, 0, 2)
    assert model.policy_parameters() == []


def test_forward_is_deterministic_in_eval_mode(small_deepvo):
    model = small_deepvo
    pair = torch.randn(2, 2, 96, 320)
    with torch.no_grad():
        a = model(pair).pose
        b = model(pair, deterministic=True, generator=torch.Generator().manual_seed(1)).pose
    assert torch.equal(a, b)


@pytest.mark.parametrize("batch_norm", [True, False])
@pytest.mark.parametrize("uncertainty", [False, True])
def test_param_count_formula_matches_module(batch_norm, uncertainty):
    cfg = deepvo_config()
    with torch.device("meta"):
        model = DeepVO(cfg, batch_norm=batch_norm, uncertainty=uncertainty)
    n = sum(p.numel() for p in model.parameters())
    assert deepvo_param_count(cfg, batch_norm, uncertainty) == n
    assert model.paper_param_count() == model.total_param_count() == n
    assert sum(p.numel() for p in model.supervised_parameters()) == n


def test_param_count_at_paper_size():
    cfg = deepvo_config(hidden=1000, height=360, width=1200)
    with torch.device("meta"):
        model = DeepVO(cfg)
    assert model.feature_size == 1024 * 6 * 19
    assert model.total_param_count() == deepvo_param_count(cfg) == 493_569_782
    first_lstm_input = 4 * 1000 * 1024 * 6 * 19
    assert first_lstm_input / model.total_param_count() > 0.9


def test_macs_match_a_count_of_the_layers_run():
    cfg = deepvo_config()
    with torch.device("meta"):
        model = DeepVO(cfg, uncertainty=True)
    count = [0]

    def hook(module: nn.Module, inputs: tuple, output) -> None:
        if isinstance(module, nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1]
            count[0] += output[0].numel() * module.in_channels * k
        elif isinstance(module, nn.Linear):
            count[0] += output[0].numel() * module.in_features
        elif isinstance(module, nn.LSTM):
            H, size = module.hidden_size, module.input_size
            for _ in range(module.num_layers):
                count[0] += 4 * H * (size + H)
                size = H

    for m in model.modules():
        if isinstance(m, (nn.Conv2d, nn.Linear, nn.LSTM)):
            m.register_forward_hook(hook)
    with torch.no_grad():
        model.forward_uncertain(torch.zeros(1, 2, 96, 320, device="meta"))
    assert count[0] == deepvo_macs(cfg, uncertainty=True)
    assert deepvo_macs(cfg) == deepvo_macs(cfg, uncertainty=True) - 6 * cfg.hidden


def test_gradient_reaches_every_parameter_but_the_unused_recurrence():
    torch.manual_seed(0)
    model = DeepVO(deepvo_config(), uncertainty=True).train()
    out, log_var = model.forward_uncertain(torch.randn(2, 2, 96, 320))
    target = torch.randn(2, 6)
    loss = ((out.pose - target) ** 2).mean() + gaussian_nll(out.pose, log_var, target).mean()
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        if name.startswith("lstm.weight_hh"):  # one step from a zero state
            assert p.grad.abs().sum() == 0, name
        else:
            assert p.grad.abs().sum() > 0, name
    # over a clip the recurrent weights learn too
    model.zero_grad()
    poses, _ = model.forward_sequence(torch.randn(1, 3, 96, 320))
    poses.square().sum().backward()
    assert all(model.lstm.get_parameter(f"weight_hh_l{k}").grad.abs().sum() > 0 for k in (0, 1))


def test_forward_sequence_of_two_frames_equals_forward(small_deepvo):
    model = small_deepvo
    frames = torch.randn(1, 4, 96, 320)
    with torch.no_grad():
        poses, (h, c) = model.forward_sequence(frames)
        first = model(frames[:, :2]).pose
        # the state carries over: the rest of the clip from the state after step one
        _, state1 = model.forward_sequence(frames[:, :2])
        rest, _ = model.forward_sequence(frames[:, 1:], state1)
    assert poses.shape == (1, 3, 6) and h.shape == c.shape == (2, 1, 32)
    assert torch.allclose(poses[:, 0], first, atol=1e-5)
    assert torch.allclose(poses[:, 1:], rest, atol=1e-5)
    with torch.no_grad():
        alone = model(frames[:, 1:3]).pose
    assert not torch.allclose(poses[:, 1], alone, atol=1e-4)


def test_bad_inputs_raise_model_error(small_deepvo):
    model = small_deepvo
    with pytest.raises(ModelError, match=r"\[B, 2, 96, 320\]"):
        model(torch.zeros(1, 2, 96, 300))
    with pytest.raises(ModelError, match="uncertainty"):
        with torch.device("meta"):
            DeepVO(deepvo_config()).forward_uncertain(torch.zeros(1, 2, 96, 320))
    with pytest.raises(ModelError, match="at least 2 frames"):
        model.forward_sequence(torch.zeros(1, 1, 96, 320))
    with pytest.raises(ModelError, match="model=deepvo"):
        DeepVO(deepvo_config(model="ramvo", policy="center"))


def test_factory_builds_deepvo():
    from ramvo.model.factory import build_model

    with torch.device("meta"):
        assert isinstance(build_model(deepvo_config()), DeepVO)


def test_espvo_config_trains_on_the_gaussian_nll():
    """uncertainty=True: the factory adds the log-variance head and HybridStep minimises the NLL."""
    from ramvo.configs import get_config
    from ramvo.errors import ConfigError
    from ramvo.model.cost import param_counts
    from ramvo.model.factory import build_model
    from ramvo.train.step import HybridStep

    cfg = deepvo_config(uncertainty=True, lr=1e-3)
    torch.manual_seed(0)
    model = build_model(cfg).train()
    assert model.log_var_head is not None
    assert param_counts(cfg)["params"] == sum(p.numel() for p in model.parameters())
    step = HybridStep(model, cfg)
    x, y = torch.randn(2, 2, 96, 320), torch.randn(2, 6)
    before = model.log_var_head.weight.detach().clone()
    logs = [step(x, y, rl_on=False) for _ in range(15)]
    assert {"nll", "log_var", "loss"} <= set(logs[0])
    out, log_var = model.forward_uncertain(x)
    expected = gaussian_nll(out.pose, log_var, y).mean()
    assert logs[-1]["nll"] > float(expected.detach()) - 1.0  # the logged NLL is the one being minimised
    assert logs[-1]["nll"] < logs[0]["nll"]
    assert not torch.equal(model.log_var_head.weight.detach(), before)  # the variance head learns
    assert get_config("espvo-small").uncertainty and get_config("espvo-small").model == "deepvo"
    with pytest.raises(ConfigError, match="deepvo"):
        get_config("ppo-256", ["uncertainty=true"])


def test_gaussian_nll_values_and_minimum():
    pred = torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.0, 2.0]])
    target = torch.zeros(1, 6)
    zero = torch.zeros(1, 6)
    assert torch.allclose(gaussian_nll(pred, zero, target), torch.tensor([2.5]))
    # the optimal log-variance of a component is log(err^2)
    log_var = torch.full((1, 6), float(np.log(4.0)), requires_grad=True)
    nll = gaussian_nll(pred, log_var, target)
    nll.backward()
    assert abs(float(log_var.grad[0, 5])) < 1e-6
    with pytest.raises(ModelError, match="equal shapes"):
        gaussian_nll(pred, torch.zeros(1, 3), target)


# ---- classical VO: geometry -------------------------------------------------

K_KITTI = np.array([[707.0912, 0.0, 601.8873], [0.0, 707.0912, 183.1104], [0.0, 0.0, 1.0]])


def project(points: np.ndarray, pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels ``[M, 2]`` of world points ``[M, 3]`` seen by a camera at ``pose`` (camera to world)."""
    cam = (points - pose[:3, 3]) @ pose[:3, :3]  # R^T (X - c), row-wise
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:]


def synthetic_matches(rel: np.ndarray, n: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Matches of random points 5..60 m ahead seen from the origin and from ``rel``."""
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-20, 20, n), rng.uniform(-3, 2, n), rng.uniform(5, 60, n)]
    p0, p1 = project(pts, np.eye(4), K_KITTI), project(pts, rel, K_KITTI)
    return p0 + rng.normal(0, 0.2, p0.shape), p1 + rng.normal(0, 0.2, p1.shape)


def test_forward_motion_comes_out_positive_z():
    rel = np.eye(4)
    rel[:3, :3] = matrix_from_euler(np.radians([0.2, -0.3, 2.0]))  # roll, pitch, yaw
    rel[:3, 3] = [0.1, 0.02, 1.0]
    p0, p1 = synthetic_matches(rel)
    est = estimate_motion(p0, p1, K_KITTI)
    assert est.ok and est.inliers > 300
    assert est.t[2] > 0.99
    assert np.allclose(est.t, rel[:3, 3] / np.linalg.norm(rel[:3, 3]), atol=0.02)
    assert angle_deg(est.R.T @ rel[:3, :3]) < 0.05
    # the swapped pair is the inverse motion: backwards
    back = estimate_motion(p1, p0, K_KITTI)
    assert back.t[2] < -0.99


def test_rotation_only_fit_of_a_turning_camera():
    rel = np.eye(4)
    rel[:3, :3] = matrix_from_euler(np.radians([0.0, 0.5, -3.0]))
    p0, p1 = synthetic_matches(rel)
    p1[:20] += 30.0  # a moving object
    R = rotation_from_tracks(p0, p1, K_KITTI)
    assert angle_deg(R.T @ rel[:3, :3]) < 0.05
    est = estimate_motion(p0, p1, K_KITTI)
    assert not est.ok  # no baseline: no point triangulates in front


def test_failures_keep_the_previous_motion():
    rng = np.random.default_rng(0)
    blank = np.full((120, 200), 128, dtype=np.uint8)
    texture = rng.integers(0, 255, (120, 200), dtype=np.uint8)
    result = ClassicalVO(K_KITTI).run([texture, blank, blank], np.array([0.5, 0.7]))
    assert result.failures == 2 and result.reasons == {"tracks": 2}
    steps = relative_poses(result.poses)
    assert np.allclose(steps[:, :3, :3], np.eye(3))
    assert np.allclose(steps[:, :3, 3], [[0, 0, 0.5], [0, 0, 0.7]])


def test_intrinsics_and_settings_are_checked():
    P0 = np.c_[K_KITTI, np.zeros(3)]
    assert np.allclose(intrinsics(P0), K_KITTI)
    with pytest.raises(DataError, match="P0"):
        intrinsics(np.eye(4))
    with pytest.raises(DataError, match="method"):
        ClassicalSettings(method="lmeds")
    with pytest.raises(DataError, match="no frames"):
        ClassicalVO(K_KITTI).run([])


# ---- classical VO: real KITTI frames ----------------------------------------

N_REAL = 40


@pytest.fixture(scope="module")
def seq07():
    from ramvo.data.kitti import read_sequence

    seq = read_sequence(KITTI, "07")
    return seq, seq.poses[:N_REAL]


@pytest.fixture(scope="module")
def classical07(seq07):
    seq, gt = seq07
    return ClassicalVO(seq.P0).run(seq.frames[:N_REAL], gt_step_lengths(gt))


@needs_kitti
def test_real_frames_beat_zero_motion(seq07, classical07):
    _, gt = seq07
    res = evaluate(gt, classical07.poses).to_dict()
    zero = evaluate(gt, zero_motion(N_REAL)).to_dict()
    assert res["rpe_rot"] < 0.1 < zero["rpe_rot"] / 10
    assert res["rpe_trans"] < 0.05 and res["ate"] < 0.1 < zero["ate"]
    assert classical07.failures <= 8
    assert classical07.tracks.min() >= 200


@needs_kitti
def test_real_frames_move_forward(seq07, classical07):
    _, gt = seq07
    steps = relative_poses(classical07.poses)
    assert np.all(steps[:, 2, 3] > 0)  # the car drives forward: +z in the camera frame
    assert np.allclose(np.linalg.norm(steps[:, :3, 3], axis=1), gt_step_lengths(gt))
    gt_yaw = np.degrees(np.arctan2(gt[-1, 0, 2], gt[-1, 2, 2]))
    yaw = np.degrees(np.arctan2(classical07.poses[-1, 0, 2], classical07.poses[-1, 2, 2]))
    assert abs(yaw - gt_yaw) < 1.0 and abs(gt_yaw) > 30  # the opening turn of 07


@needs_kitti
def test_arrays_resized_frames_and_convenience(seq07):
    from ramvo.data.preprocess import load_gray

    seq, gt = seq07
    n = 10
    scale = gt_step_lengths(gt[:n])
    vo = ClassicalVO(seq.P0)
    from_paths = vo.predict(seq.frames[:n], scale)
    from_arrays = vo.predict([load_gray(f) for f in seq.frames[:n]], scale)
    assert np.allclose(from_paths, from_arrays)
    assert np.allclose(classical_trajectory(KITTI, "07", max_frames=n), from_paths)
    half = ClassicalVO(seq.P0, ClassicalSettings(scale=0.5)).predict(seq.frames[:n], scale)
    assert evaluate(gt[:n], half).rpe.rot_rmse < 0.2
    unit = classical_trajectory(KITTI, "07", use_gt_scale=False, max_frames=n)
    assert np.allclose(np.linalg.norm(relative_poses(unit)[:, :3, 3], axis=1), 1.0)
    with pytest.raises(DataError, match="step lengths"):
        vo.predict(seq.frames[:n], scale[:-1])


def test_espvo_predicts_its_uncertainty_through_the_api_and_the_cli(tiny_data, cache_dir, tmp_path, capsys):
    """Odometry returns ESP-VO's predicted std per pair; `ramvo predict --sigma-out` writes it."""
    from ramvo.cli import main
    from ramvo.data.kitti import read_image_folder
    from ramvo.predict import Odometry
    from ramvo.train.trainer import TrainOptions, train

    def trained(cfg: RamvoConfig, out: Path) -> Path:
        res = train(cfg, TrainOptions(data=tiny_data, split="synthetic", out=out, epochs=1, cache_dir=cache_dir,
                                      progress=False, max_batches_per_epoch=1))
        return res.last_checkpoint

    espvo = trained(deepvo_config(uncertainty=True, batch_size=2, num_workers=0, epochs=1), tmp_path / "espvo")
    frames = read_image_folder(tiny_data / "sequences" / "02" / "image_0")
    vo = Odometry.from_checkpoint(espvo)
    pred = vo.predict(frames)
    assert vo.has_uncertainty and pred.sigma is not None
    assert pred.sigma.shape == (len(frames) - 1, 6) and np.all(pred.sigma > 0)
    # the head was trained 1 step from log-variance 0: about the training targets' std
    np.testing.assert_allclose(pred.sigma[0], vo.target_stats.std, rtol=0.2)

    out, sig = tmp_path / "02.txt", tmp_path / "02-sigma.csv"
    args = ["predict", "--checkpoint", str(espvo), "--images", str(tiny_data / "sequences" / "02" / "image_0"),
            "--out", str(out), "--no-progress"]
    assert main([*args, "--sigma-out", str(sig)]) == 0
    lines = sig.read_text().splitlines()
    assert lines[0] == "pair,roll,pitch,yaw,x,y,z" and len(lines) == len(frames)
    np.testing.assert_allclose([float(v) for v in lines[1].split(",")[1:]], pred.sigma[0], rtol=1e-4)

    # the ONNX graph carries the log-variance as a third output: same std from onnxruntime
    from ramvo.export import OnnxOdometry, max_abs_diff

    onnx_vo = OnnxOdometry.from_checkpoint(espvo)
    assert onnx_vo.has_uncertainty
    assert max_abs_diff(onnx_vo.model, vo.model) < 1e-4  # pose, locations and log-variance
    np.testing.assert_allclose(onnx_vo.predict(frames).sigma, pred.sigma, rtol=1e-4)
    sig_onnx = tmp_path / "02-sigma-onnx.csv"
    assert main([*args, "--engine", "onnx", "--sigma-out", str(sig_onnx)]) == 0
    onnx_lines = sig_onnx.read_text().splitlines()
    assert len(onnx_lines) == len(lines)
    np.testing.assert_allclose([float(v) for v in onnx_lines[1].split(",")[1:]], pred.sigma[0], rtol=1e-4)

    deepvo = trained(deepvo_config(batch_size=2, num_workers=0, epochs=1), tmp_path / "deepvo")
    assert Odometry.from_checkpoint(deepvo).predict(frames).sigma is None
    capsys.readouterr()
    sig2 = tmp_path / "none.csv"
    args[2] = str(deepvo)
    assert main([*args, "--sigma-out", str(sig2)]) == 1
    assert "predicts no uncertainty" in capsys.readouterr().err and not sig2.exists()
    assert main([*args, "--engine", "onnx", "--sigma-out", str(sig2)]) == 1
    assert "predicts no uncertainty" in capsys.readouterr().err and not sig2.exists()
