"""Training: learning works, checkpoints are complete and safe, resume is exact."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import code_checkpoint, copy_run, tiny_overrides

from ramvo.checkpoint import FORMAT_VERSION, load_checkpoint, save_checkpoint
from ramvo.configs import RamvoConfig, get_config
from ramvo.data.camera import KITTI_CAMERA
from ramvo.errors import CheckpointError, TrainError
from ramvo.train.trainer import TrainOptions, train


def _cfg(name: str = "ppo-256", **extra: object):
    return get_config(name, tiny_overrides(**extra))


def _opts(data: Path, out: Path, cache: Path, **kw: object) -> TrainOptions:
    return TrainOptions(data=data, split="synthetic", out=out, cache_dir=cache, progress=False,
                        device="cpu", **kw)


def test_overfits_a_tiny_synthetic_set(tiny_data, cache_dir):
    from ramvo.data.cache import build_cache
    from ramvo.data.dataset import PairDataset, stats_from_sequences
    from ramvo.data.preprocess import PreprocessSettings
    from ramvo.model.factory import build_model
    from ramvo.train.losses import supervised_loss

    cfg = _cfg("random-8", glimpses=2, hidden=64)
    settings = PreprocessSettings(width=cfg.width, height=cfg.height)
    seqs = [build_cache(tiny_data, n, cache_dir=cache_dir, settings=settings, progress=False) for n in ("00", "01")]
    img, tgt = stats_from_sequences(seqs)
    ds = PairDataset(seqs, img, tgt)
    pairs, targets = zip(*(ds[i] for i in range(4)))
    x, y = torch.stack(pairs), torch.stack(targets)
    torch.manual_seed(0)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.supervised_parameters(), lr=1e-3)
    losses = []
    for _ in range(80):
        loss = supervised_loss(model(x, deterministic=True).pose, y, 1.0)[0].mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


def test_training_pairs_get_the_configs_augmentations(tiny_data, cache_dir, tmp_path):
    from ramvo.train.trainer import Trainer

    cfg = get_config("ppo-256", [*tiny_overrides(), "skip_augment=0.25", "photometric_augment=0.1",
                                 "reverse_augment=true", "static_augment=0.1"])
    trainer = Trainer(cfg, TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / "run",
                                        cache_dir=cache_dir, progress=False, device="cpu"))
    trainer._load_data()
    ds = trainer.train_set
    assert (ds.skip, ds.photometric, ds.reverse, ds.flip, ds.static) == (0.25, 0.1, True, cfg.flip_augment, 0.1)
    assert all(v.skip == 0 and v.photometric == 0 and not v.reverse and v.static == 0
               for v in trainer.val_sets.values())
    # the targets are z-scored by the statistics of the mixture that training draws
    from ramvo.data.dataset import stats_from_sequences

    _, mixed = stats_from_sequences(trainer.train_seqs, skip=0.25, reverse=True, static=0.1)
    _, one = stats_from_sequences(trainer.train_seqs)
    assert np.array_equal(trainer.target_stats.mean, mixed.mean) and not np.array_equal(mixed.mean, one.mean)
    assert all(v.target_stats is trainer.target_stats for v in trainer.val_sets.values())


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path)["model"]


@pytest.mark.parametrize("rl", ["ppo", "reinforce"])
def test_resume_is_bit_identical(tiny_data, cache_dir, tmp_path, rl):
    cfg = _cfg("ppo-256", rl=rl, rl_start_epoch=1)
    full = train(cfg, _opts(tiny_data, tmp_path / "full", cache_dir, epochs=3, deterministic=True))
    part = train(cfg, _opts(tiny_data, tmp_path / "part", cache_dir, epochs=1, deterministic=True))
    assert part.history[-1]["epoch"] == 1
    resumed = train(cfg, _opts(tiny_data, tmp_path / "part", cache_dir, epochs=3, resume=True, deterministic=True))
    a, b = _weights(full.last_checkpoint), _weights(resumed.last_checkpoint)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    sa, sb = load_checkpoint(full.last_checkpoint), load_checkpoint(resumed.last_checkpoint)
    assert sa["step"] == sb["step"] and sa["epoch"] == sb["epoch"] == 3
    assert [h["loss"] for h in sa["history"]] == [h["loss"] for h in sb["history"]]
    if rl == "ppo":
        ma, mb = sa["ppo_memory"]["batches"], sb["ppo_memory"]["batches"]
        assert len(ma) == len(mb) == 1 and torch.equal(ma[0]["states"], mb[0]["states"])


def test_resume_keeps_the_runs_own_statistics(tiny_data, cache_dir, tmp_path, caplog):
    """A run resumed after its statistics would be computed otherwise (other data, or a
    ramvo whose statistics changed) normalises as it began."""
    cfg = _cfg("ppo-256", rl="none")
    out = tmp_path / "run"
    part = train(cfg, _opts(tiny_data, out, cache_dir, epochs=1))
    state = load_checkpoint(part.last_checkpoint)
    started = {k: dict(state[k]) for k in ("image_stats", "target_stats")}
    state["target_stats"]["std"] = [2 * v for v in state["target_stats"]["std"]]
    state["image_stats"]["mean"] += 1.0
    save_checkpoint(part.last_checkpoint, state)
    with caplog.at_level("WARNING"):
        resumed = train(cfg, _opts(tiny_data, out, cache_dir, epochs=2, resume=True))
    assert "keeping the run's own" in caplog.text
    after = load_checkpoint(resumed.last_checkpoint)
    assert after["epoch"] == 2
    assert after["target_stats"] == state["target_stats"] != started["target_stats"]
    assert after["image_stats"] == state["image_stats"] != started["image_stats"]


def test_checkpoint_is_complete(tiny_run):
    state = load_checkpoint(tiny_run / "checkpoints" / "last.pt")
    for key in ("model", "opt_sup", "opt_rl", "ppo_memory", "config", "image_stats", "target_stats", "epoch",
                "batch", "step", "rng", "preprocess", "camera", "fps", "format_version"):
        assert key in state, key
    assert state["format_version"] == FORMAT_VERSION
    assert state["camera"] == KITTI_CAMERA.to_dict() and state["fps"] == pytest.approx(10.0)  # synth's
    assert (tiny_run / "history.jsonl").read_text().count("\n") == 1
    assert (tiny_run / "checkpoints" / "best.pt").exists()
    assert not list((tiny_run / "checkpoints").glob("*.tmp"))


def test_existing_run_needs_resume_and_same_config(tiny_data, cache_dir, tiny_run, tmp_path):
    cfg = _cfg()
    copy_run(tiny_run, tmp_path / "run")
    with pytest.raises(TrainError, match="--resume"):
        train(cfg, _opts(tiny_data, tmp_path / "run", cache_dir, epochs=1))
    with pytest.raises(TrainError, match="another config"):
        train(cfg.replace(lr=0.5), _opts(tiny_data, tmp_path / "run", cache_dir, epochs=2, resume=True))


def test_resume_may_extend_a_run_that_its_budget_ended(tiny_data, cache_dir, tmp_path):
    """How long a run goes on is no part of what it trains: a resume may raise the budget."""
    out = tmp_path / "run"
    ended = train(_cfg(budget_cpu_s=1e-3), _opts(tiny_data, out, cache_dir, epochs=3))
    assert [h["epoch"] for h in ended.history] == [1]  # the budget ends it after its first epoch
    resumed = train(_cfg(budget_cpu_s=0.0), _opts(tiny_data, out, cache_dir, epochs=2, resume=True))
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    assert load_checkpoint(resumed.last_checkpoint)["config"]["budget_cpu_s"] == 0.0
    with pytest.raises(TrainError, match="differs in: lr"):  # what it trains must still match
        train(_cfg(budget_cpu_s=0.0, lr=0.5), _opts(tiny_data, out, cache_dir, epochs=3, resume=True))


def test_resume_a_run_saved_before_a_field_existed(tiny_data, cache_dir, tiny_run, tmp_path):
    """A field added later takes its default: older runs resume, and keep their names."""
    cfg = _cfg()
    last = copy_run(tiny_run, tmp_path / "run") / "checkpoints" / "last.pt"
    state = torch.load(last, weights_only=True)
    assert state["config"]["precision"] == RamvoConfig().precision
    saved = RamvoConfig.from_dict(dict(state["config"]))
    del state["config"]["precision"]  # as written by a version without the field
    torch.save(state, last)
    assert RamvoConfig.from_dict(state["config"]).config_hash() == saved.config_hash()
    resumed = train(cfg, _opts(tiny_data, tmp_path / "run", cache_dir, epochs=2, resume=True))
    assert load_checkpoint(resumed.last_checkpoint)["epoch"] == 2
    state["config"]["depth"] = 3  # a field this version does not know
    torch.save(state, last)
    with pytest.raises(TrainError, match="not valid here"):
        train(cfg, _opts(tiny_data, tmp_path / "run", cache_dir, epochs=3, resume=True))


def test_checkpoint_with_pickled_code_is_refused_not_run(tmp_path):
    marker = tmp_path / "pwned"
    evil = code_checkpoint(tmp_path / "evil.pt", marker)
    with pytest.raises(CheckpointError, match="could run code"):
        load_checkpoint(evil)
    assert not marker.exists()


def test_bad_checkpoints_are_refused(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(os.urandom(4096))
    with pytest.raises(CheckpointError, match="not a ramvo checkpoint"):
        load_checkpoint(junk)
    newer = tmp_path / "newer.pt"
    save_checkpoint(newer, {"config": {}, "model": {}, "image_stats": {}, "target_stats": {}})
    state = torch.load(newer, weights_only=True)
    state["format_version"] = FORMAT_VERSION + 1
    torch.save(state, newer)
    with pytest.raises(CheckpointError, match="newer"):
        load_checkpoint(newer)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")


def test_mismatched_weights_are_refused(tiny_run, tmp_path):
    from ramvo.predict import Odometry

    state = load_checkpoint(tiny_run / "checkpoints" / "last.pt")
    state["config"]["hidden"] = 48
    bad = tmp_path / "bad.pt"
    torch.save(state, bad)
    with pytest.raises(CheckpointError, match="do not match"):
        Odometry.from_checkpoint(bad)


def test_predict_gives_one_pose_per_frame_starting_at_identity(tiny_data, tiny_run):
    from ramvo.data.kitti import read_sequence
    from ramvo.predict import Odometry

    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "best.pt")
    frames = read_sequence(tiny_data, "02").frames
    pred = vo.predict(frames, batch_size=3)
    assert pred.poses.shape == (len(frames), 4, 4)
    assert np.array_equal(pred.poses[0], np.eye(4))
    assert pred.locations.shape == (len(frames) - 1, 3, 2)
    streamed = np.stack([vo.step(f) for f in frames])
    np.testing.assert_allclose(streamed, pred.poses, atol=1e-6)


def _torchrun_train(tiny_data: Path, cache_dir: Path, out: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "ramvo", "train", "--config", "ppo-256", "--data", str(tiny_data), "--split", "synthetic",
           "--out", str(out), "--epochs", "1", "--cache", str(cache_dir), "--no-progress", "--device", "cpu"]
    for o in tiny_overrides():
        cmd += ["--set", o]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)


def _ranks_stderr(proc: subprocess.CompletedProcess[str]) -> str:
    """The ranks' own messages: they come before torchrun's traceback, which would fill the tail."""
    return proc.stderr[: proc.stderr.rfind("Traceback (most recent call last)")][-3000:]


def test_torchrun_two_cpu_processes(tiny_data, cache_dir, tmp_path):
    out = tmp_path / "ddp"
    proc = _torchrun_train(tiny_data, cache_dir, out)
    if proc.returncode != 0 and re.search(r"exitcode\s*:\s*-(?!15\b)\d+", proc.stderr):
        # A rank killed by a signal (not SIGTERM, which torchrun sends to the others) crashed in
        # native code: once, under a parallel suite, a rank died of SIGABRT in the gloo transport
        # and could not be reproduced in 14 runs alone or under load. Report it and try once more;
        # a Python error (exit 1) or a second crash fails the test.
        warnings.warn(f"torchrun: a rank crashed, retrying once:\n{_ranks_stderr(proc)}", stacklevel=1)
        shutil.rmtree(out, ignore_errors=True)
        proc = _torchrun_train(tiny_data, cache_dir, out)
    assert proc.returncode == 0, _ranks_stderr(proc) + "\n...\n" + proc.stderr[-1500:]
    state = load_checkpoint(out / "checkpoints" / "last.pt")
    # 2 training sequences of 12 frames = 22 pairs; each rank takes half in batches of 4 -> 3 steps
    assert state["step"] == 3 and state["epoch"] == 1


def test_bf16_step_learns_and_keeps_float32_weights():
    """precision=bf16: the forward runs under bfloat16 autocast; weights, losses and PPO stay float32."""
    from ramvo.model.factory import build_model
    from ramvo.train.step import HybridStep

    torch.manual_seed(0)
    x, y = torch.randn(4, 2, 64, 160), torch.randn(4, 6)
    losses = {}
    for precision in ("fp32", "bf16"):
        cfg = get_config("ppo-256", ["hidden=64", "glimpses=3", "height=64", "width=160", "lr=3e-3",
                                     "ppo_updates=2", f"precision={precision}"])
        torch.manual_seed(1)
        model = build_model(cfg).train()
        before = {k: v.detach().clone() for k, v in model.state_dict().items()}
        step = HybridStep(model, cfg)
        logs = [step(x, y, rl_on=True) for _ in range(12)]
        assert all(p.dtype == torch.float32 for p in model.parameters())
        # every trained part learns under autocast, not only a bias: each weight matrix of the
        # glimpse network, the core and the regressor moved
        for part in ("glimpse", "core", "regressor"):
            weights = {k: v for k, v in model.state_dict().items() if k.startswith(part + ".") and v.ndim >= 2}
            assert weights, part
            frozen = [k for k, v in weights.items() if torch.equal(v, before[k])]
            assert not frozen, f"{precision}: {part} weights did not change: {frozen}"
        assert all(np.isfinite(v) for rec in logs for v in rec.values())
        assert step.memory.tensors()["states"].dtype == torch.float32
        losses[precision] = [rec["loss"] for rec in logs]
    # same start (same weights, the forward differs only by rounding), and bf16 learns as fp32 does
    assert losses["bf16"][0] == pytest.approx(losses["fp32"][0], rel=0.05)
    assert losses["fp32"][-1] < 0.85 * losses["fp32"][0], losses["fp32"]
    assert losses["bf16"][-1] < 0.85 * losses["bf16"][0], losses["bf16"]
    assert losses["bf16"][-1] == pytest.approx(losses["fp32"][-1], rel=0.2)
