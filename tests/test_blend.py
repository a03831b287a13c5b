"""A fine-tuning blended with the weights it started from."""

from __future__ import annotations

import pytest
import torch

from ramvo.checkpoint import load_checkpoint, save_checkpoint
from ramvo.errors import CheckpointError
from ramvo.train.blend import blend_checkpoint, blend_weights


def test_blend_weights_interpolates_tensor_by_tensor():
    fine = {"w": torch.tensor([0.0, 2.0]), "i": torch.tensor([3, 4])}
    init = {"w": torch.tensor([4.0, 6.0]), "i": torch.tensor([3, 4])}
    assert torch.equal(blend_weights(fine, init, 0.0)["w"], fine["w"])
    assert torch.equal(blend_weights(fine, init, 1.0)["w"], init["w"])
    assert torch.allclose(blend_weights(fine, init, 0.25)["w"], torch.tensor([1.0, 3.0]))
    assert torch.equal(blend_weights(fine, init, 0.5)["i"], fine["i"])
    with pytest.raises(CheckpointError, match=r"in \[0, 1\]"):
        blend_weights(fine, init, 1.5)
    with pytest.raises(CheckpointError, match="different models"):
        blend_weights(fine, {"w": init["w"]}, 0.5)
    with pytest.raises(CheckpointError, match="different models"):
        blend_weights(fine, {**init, "w": torch.zeros(3)}, 0.5)
    with pytest.raises(CheckpointError, match="integers that differ"):
        blend_weights(fine, {**init, "i": torch.tensor([3, 5])}, 0.5)


def test_blend_checkpoint_keeps_the_fine_tunings_statistics_and_predicts(tiny_data, tiny_run, tmp_path):
    import numpy as np

    from ramvo.data.kitti import read_sequence
    from ramvo.predict import Odometry

    fine_path = tiny_run / "checkpoints" / "last.pt"
    fine = load_checkpoint(fine_path)
    init = dict(fine)
    init["model"] = {k: v + 1.0 if v.is_floating_point() else v for k, v in fine["model"].items()}
    init["target_stats"] = {"mean": [0.0] * 6, "std": [9.0] * 6}
    init_path = save_checkpoint(tmp_path / "init.pt", init)
    out = blend_checkpoint(fine_path, init_path, 0.25, tmp_path / "blend.pt")
    blended = load_checkpoint(out)
    k = next(k for k, v in fine["model"].items() if v.is_floating_point())
    assert torch.allclose(blended["model"][k], fine["model"][k] + 0.25)
    assert blended["target_stats"] == fine["target_stats"] and blended["config"] == fine["config"]
    assert blended["blend"] == {"fine": str(fine_path), "init": str(init_path), "alpha": 0.25}
    assert "opt_sup" not in blended and "calibration" not in blended
    frames = read_sequence(tiny_data, "02").frames[:4]
    same = blend_checkpoint(fine_path, init_path, 0.0, tmp_path / "same.pt")
    own = Odometry.from_checkpoint(fine_path).predict(frames).poses
    assert np.allclose(Odometry.from_checkpoint(same).predict(frames).poses, own)
    assert not np.allclose(Odometry.from_checkpoint(out).predict(frames).poses, own)


def test_renormalised_weights_predict_the_same_poses_in_other_units():
    import numpy as np
    from conftest import tiny_overrides

    from ramvo.configs import get_config
    from ramvo.data.targets import TargetStats
    from ramvo.model.factory import build_model
    from ramvo.train.blend import renormalise_output

    torch.manual_seed(0)
    model = build_model(get_config("ppo-256", tiny_overrides()))
    src = TargetStats(mean=np.array([0.0, 0.0, 0.001, 0.0, -0.02, 0.93]), std=np.array([0.002, 0.003, 0.017, 0.024, 0.024, 0.33]))
    dst = TargetStats(mean=np.array([0.0, 0.0, 0.002, 0.001, -0.014, 0.73]), std=np.array([0.002, 0.002, 0.017, 0.021, 0.018, 0.46]))
    pair = torch.randn(2, 2, 96, 320)
    model.eval()
    with torch.no_grad():
        before = model(pair, deterministic=True).pose.double().numpy() * src.std + src.mean
        model.load_state_dict(renormalise_output(model.state_dict(), src, dst))
        after = model(pair, deterministic=True).pose.double().numpy() * dst.std + dst.mean
    assert np.allclose(before, after, atol=1e-6)
    with pytest.raises(CheckpointError, match="same target statistics"):
        renormalise_output({"w": torch.zeros(1)}, src, dst)


def test_a_soup_is_the_mean_of_its_checkpoints(tiny_run, tmp_path):
    from ramvo.train.blend import soup_checkpoint

    fine_path = tiny_run / "checkpoints" / "last.pt"
    fine = load_checkpoint(fine_path)
    other = dict(fine)
    other["model"] = {k: v + 2.0 if v.is_floating_point() else v for k, v in fine["model"].items()}
    other_path = save_checkpoint(tmp_path / "other.pt", other)
    third = save_checkpoint(tmp_path / "third.pt", {**other, "model": {k: v + 2.0 if v.is_floating_point() else v
                                                                       for k, v in other["model"].items()}})
    soup = load_checkpoint(soup_checkpoint([fine_path, other_path, third], tmp_path / "soup.pt"))
    k = next(k for k, v in fine["model"].items() if v.is_floating_point())
    assert torch.allclose(soup["model"][k], fine["model"][k] + 2.0, atol=1e-6)  # (0 + 2 + 4) / 3
    assert soup["target_stats"] == fine["target_stats"] and len(soup["soup"]) == 3
    with pytest.raises(CheckpointError, match="at least one"):
        soup_checkpoint([], tmp_path / "none.pt")


def test_init_units_starts_the_fine_tuning_at_the_starts_own_poses(tiny_data, cache_dir, tiny_run, tmp_path):
    import numpy as np
    from conftest import tiny_overrides

    from ramvo.configs import RamvoConfig, get_config
    from ramvo.data.targets import TargetStats
    from ramvo.train.blend import renormalise_output
    from ramvo.train.trainer import TrainOptions, Trainer

    start = load_checkpoint(tiny_run / "checkpoints" / "last.pt")
    start["target_stats"] = {"mean": [0.0, 0.0, 0.0, 0.0, 0.0, 0.5], "std": [0.01] * 5 + [0.2]}
    init = save_checkpoint(tmp_path / "start.pt", start)
    cfg = RamvoConfig.from_dict(start["config"])
    for units in (False, True):
        trainer = Trainer(get_config(cfg.name, [*tiny_overrides(), f"init_units={str(units).lower()}"])
                          .replace(**{k: getattr(cfg, k) for k in ("hidden", "glimpses", "height", "width")}),
                          TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / f"run{units}",
                                       cache_dir=cache_dir, progress=False, device="cpu", init_from=init))
        trainer._load_data()
        trainer._build()
        want = start["model"] if not units else renormalise_output(
            start["model"], TargetStats.from_dict(start["target_stats"]), trainer.target_stats)
        got = trainer.model.state_dict()
        assert all(torch.equal(got[k], want[k]) for k in want)
        head = "regressor.translation.2.bias"
        assert np.allclose(got[head].numpy(), start["model"][head].numpy()) != units
