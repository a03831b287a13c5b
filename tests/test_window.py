"""Windows of consecutive pairs and the loss on their summed motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import tiny_overrides

from ramvo.configs import get_config
from ramvo.errors import ConfigError, ModelError, TrainError
from ramvo.train.losses import supervised_loss, window_loss
from ramvo.train.trainer import TrainOptions, Trainer, train, window_starts


def test_window_loss_weighs_persistent_errors_by_the_window_and_cancels_alternating_ones():
    W, target = 4, torch.zeros(8, 6)
    persistent = torch.full((8, 6), 0.5)
    alternating = persistent * torch.tensor([1.0, -1.0]).repeat(4)[:, None]
    per_pair = supervised_loss(persistent, target, 1.0)[0].mean()
    assert torch.allclose(window_loss(persistent, target, W, 1.0), W * per_pair * torch.ones(2))
    assert torch.allclose(window_loss(alternating, target, W, 1.0), torch.zeros(2))
    # independent errors cost about what they cost per pair
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(4000, 6, generator=g)
    ratio = window_loss(noise, target.new_zeros(4000, 6), W, 1.0).mean() / supervised_loss(noise, 0 * noise, 1.0)[0].mean()
    assert abs(float(ratio) - 1.0) < 0.1
    # rotation (the first three) and translation are weighed as in the pair loss
    rot = torch.zeros(4, 6)
    rot[:, 2] = 1.0
    assert math.isclose(float(window_loss(rot, 0 * rot, 4, 3.0)[0]), 3.0 * 4 / 3, rel_tol=1e-6)
    with pytest.raises(ModelError, match="whole windows"):
        window_loss(torch.zeros(6, 6), torch.zeros(6, 6), 4, 1.0)


def test_window_starts_tile_each_sequence_without_crossing_it():
    counts = [11, 3, 20]
    for epoch in range(5):
        starts = window_starts(counts, 4, seed=7, epoch=epoch)
        assert len(starts) == 3 and len(starts[1]) == 0  # 3 pairs hold no window of 4
        bounds = np.cumsum([0, *counts])
        for k, s in enumerate(starts):
            s = s.numpy()
            assert np.all(s >= bounds[k]) and np.all(s + 4 <= bounds[k + 1])
            assert np.all(np.diff(s) == 4)  # non-overlapping, consecutive
            assert len(s) == (counts[k] - (s[0] - bounds[k] if len(s) else 0)) // 4
        again = window_starts(counts, 4, seed=7, epoch=epoch)
        assert all(torch.equal(a, b) for a, b in zip(starts, again))
    offsets = {int(window_starts(counts, 4, seed=7, epoch=e)[2][0]) - 14 for e in range(20)}
    assert len(offsets) > 1  # the cut moves from epoch to epoch


def test_windowed_batches_are_consecutive_pairs_sharing_their_flip(tiny_data, cache_dir, tmp_path):
    cfg = get_config("ppo-256", [*tiny_overrides(batch_size=4), "flip_augment=true", "window=2", "window_loss=1"])
    trainer = Trainer(cfg, TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / "run",
                                        cache_dir=cache_dir, progress=False, device="cpu"))
    trainer._load_data()
    batches = trainer._batches()
    ds = trainer.train_set
    seen = torch.cat(batches)
    # every pair at most once, and all but at most one pair a drive (the offset's) in some window
    assert len(seen) == len(set(seen.tolist())) >= trainer.own_pairs - len(trainer.train_seqs)
    for b in batches:
        for w in b.reshape(-1, 2).tolist():
            (k0, t0), (k1, t1) = ds.locate(w[0]), ds.locate(w[1])
            assert k0 == k1 and t1 == t0 + 1
    torch.manual_seed(1)
    flips = 0
    for _ in range(10):
        idx = batches[0].tolist()
        _, targets = ds.batch(idx, window=2)
        raw = np.stack([ds.target_stats.normalize(ds.raw_target(i)) for i in idx])
        mirrored = np.stack([ds.target_stats.normalize(ds.raw_target(i, flipped=True)) for i in idx])
        flipped = [bool(np.allclose(t, m, atol=1e-5) and not np.allclose(t, r, atol=1e-5))
                   for t, r, m in zip(targets.numpy(), raw, mirrored)]
        assert flipped[0] == flipped[1] and flipped[2] == flipped[3]
        flips += sum(flipped)
    assert 0 < flips < 40  # flips are drawn, window by window
    with pytest.raises(ValueError, match="whole windows"):
        ds.batch(batches[0].tolist()[:3], window=2)
    # the data loader's workers read whole batches the same way
    from ramvo.train.trainer import _WindowBatches

    torch.manual_seed(5)
    here = ds.batch(batches[1].tolist(), window=2)
    torch.manual_seed(5)
    there = _WindowBatches(ds, batches, 2)[1]
    assert len(_WindowBatches(ds, batches, 2)) == len(batches)
    assert all(torch.equal(a, b) for a, b in zip(here, there))


@pytest.mark.filterwarnings("ignore:.*the policy is never trained")
def test_a_windowed_run_logs_its_window_loss_and_resumes_exactly(tiny_data, cache_dir, tmp_path):
    cfg = get_config("ppo-256", [*tiny_overrides(batch_size=4), "window=2", "window_loss=1", "rl_start_epoch=1",
                                         "epochs=2"])

    def opts(out, **kw):
        return TrainOptions(data=tiny_data, split="synthetic", out=out, cache_dir=cache_dir, progress=False,
                            device="cpu", deterministic=True, **kw)

    full = train(cfg, opts(tmp_path / "full", epochs=2))
    assert all(h["loss_window"] > 0 for h in full.history)
    train(cfg, opts(tmp_path / "part", epochs=1))
    resumed = train(cfg, opts(tmp_path / "part", epochs=2, resume=True))
    from ramvo.checkpoint import load_checkpoint

    a, b = load_checkpoint(full.last_checkpoint)["model"], load_checkpoint(resumed.last_checkpoint)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_window_settings_are_checked(tiny_data, cache_dir, tmp_path):
    with pytest.raises(ConfigError, match="multiple of window=3"):
        get_config("ppo-256", [*tiny_overrides(batch_size=4), "window=3"])
    with pytest.raises(ConfigError, match="set window >= 2"):
        get_config("ppo-256", [*tiny_overrides(), "window_loss=1"])
    cfg = get_config("ppo-256", [*tiny_overrides(batch_size=32), "window=16"])
    trainer = Trainer(cfg, TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / "run",
                                        cache_dir=cache_dir, progress=False, device="cpu"))
    trainer._load_data()
    with pytest.raises(TrainError, match="window=16 is longer than every training drive"):
        trainer._batches()


def test_the_committed_window_runs_are_the_recipe():
    import json
    from pathlib import Path

    from ramvo.configs import RamvoConfig
    from ramvo.experiment.loo import RECIPES, recipe_config

    path = Path(__file__).resolve().parents[1] / "docs" / "runs" / "loo-window"
    name = "kitti-subset-road-rehearse-lr1e-4-window4"
    committed = json.loads((path / f"{name}-loo-07-config.json").read_text())
    cfg = recipe_config(name, budget_cpu_s=0, epochs=4)
    assert RamvoConfig.from_dict(committed) == cfg and (cfg.window, cfg.window_loss) == (4, 1.0)
    base = recipe_config("kitti-subset-road-rehearse-lr1e-4")
    assert cfg.replace(window=1, window_loss=0.0) == base.replace(epochs=4, budget_cpu_s=0.0)
    assert RECIPES[name].rehearse == RECIPES["kitti-subset-road-rehearse-lr1e-4"].rehearse


@pytest.mark.filterwarnings("ignore:.*the policy is never trained")
def test_a_moving_average_run_validates_and_saves_the_average_and_resumes_exactly(tiny_data, cache_dir, tmp_path):
    from ramvo.checkpoint import load_checkpoint, strip_checkpoint

    cfg = get_config("ppo-256", [*tiny_overrides(batch_size=4), "ema=0.9", "rl_start_epoch=1", "epochs=2"])

    def opts(out, **kw):
        return TrainOptions(data=tiny_data, split="synthetic", out=out, cache_dir=cache_dir, progress=False,
                            device="cpu", deterministic=True, **kw)

    full = train(cfg, opts(tmp_path / "full", epochs=2))
    state = load_checkpoint(full.last_checkpoint)
    avg, trained = state["model"], state["train_model"]
    assert avg.keys() == trained.keys() and state["ema_count"] == state["step"]
    assert any(not torch.equal(avg[k], trained[k]) for k in avg)
    train(cfg, opts(tmp_path / "part", epochs=1))
    resumed = train(cfg, opts(tmp_path / "part", epochs=2, resume=True))
    again = load_checkpoint(resumed.last_checkpoint)
    for key in ("model", "train_model"):
        assert all(torch.equal(state[key][k], again[key][k]) for k in state[key]), key
    assert [h["val_ate"] for h in full.history] == [h["val_ate"] for h in resumed.history]
    # what predicts is the average; the stripped file has no training weights
    small = load_checkpoint(strip_checkpoint(full.last_checkpoint, tmp_path / "small.pt"))
    assert "train_model" not in small and all(torch.equal(small["model"][k], avg[k]) for k in avg)
    with pytest.raises(ConfigError, match="below 1"):
        get_config("ppo-256", [*tiny_overrides(), "ema=1"])
