"""Interrupted work resumes exactly; a crash never leaves a half-written file.

* Ctrl-C during ``ramvo train``: exit 130, one line saying where the checkpoint
  is and how to resume; ``--resume`` then ends with the weights of a run that
  was never interrupted.
* SIGKILL at seeded random moments of ``ramvo train --deterministic`` with a
  checkpoint after every batch: ``last.pt`` is always absent or complete, and
  resuming to the end gives bit-identical weights.
* A non-finite loss stops training with the step named; the last checkpoint
  stays loadable.
* A full disk while a checkpoint is written keeps the previous one.
* ``ramvo synth`` and ``ramvo prepare`` killed mid-way leave no half file.
"""

from __future__ import annotations

import errno
import os
import random
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
from conftest import cli_argv, refused, tiny_overrides

from ramvo.checkpoint import load_checkpoint, save_checkpoint
from ramvo.errors import RamvoError

TINY = [a for o in tiny_overrides() for a in ("--set", o)]
EPOCHS = 3
BATCHES = 2  # updates an epoch (--max-batches): 6 in all, each followed by a checkpoint
# the subprocesses compute with as many threads as this process, which trains the reference run
# (torch starts with MKL's thread count where OMP_NUM_THREADS and MKL_NUM_THREADS differ)
THREADS = str(torch.get_num_threads())
ENV = {**os.environ, "OMP_NUM_THREADS": THREADS, "MKL_NUM_THREADS": THREADS, "PYTHONDONTWRITEBYTECODE": "1"}
TMP_NAME = re.compile(r"^\..+\.tmp$")


def _train_cmd(data: Path, cache: Path, out: Path, *extra: object) -> list[str]:
    return cli_argv("train", "--config", "ppo-256", "--data", data, "--split", "synthetic", "--out", out,
                    "--cache", cache, "--epochs", EPOCHS, "--max-batches", BATCHES, "--no-progress",
                    "--device", "cpu", "--deterministic", "--checkpoint-seconds", "0", *TINY, *extra)


def _run(cmd: list[str], timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=ENV)


def _start(cmd: list[str]) -> subprocess.Popen[str]:
    # own process group, so that a kill reaches the worker processes too (and only them)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
                            start_new_session=True)


def _wait_for(condition, proc: subprocess.Popen[str], timeout: float = 180, what: str = "") -> bool:
    """Poll ``condition()`` until true (True) or the process ends first (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc.poll() is not None:
            return bool(condition())
        time.sleep(0.01)
    _kill(proc)
    raise AssertionError(f"timed out waiting for {what}")


def _kill(proc: subprocess.Popen[str], sig: int = signal.SIGKILL) -> str:
    """Kill the process group of ``proc`` (if still running); return its stderr."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
    return proc.communicate(timeout=60)[1]


def _stamp(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return (st.st_ino, st.st_mtime_ns)


def _check_checkpoints(ckpt_dir: Path) -> None:
    """After a crash: every *.pt loads; anything else is an ignored hidden temp file."""
    if not ckpt_dir.exists():
        return
    for p in ckpt_dir.iterdir():
        if p.suffix == ".pt":
            state = load_checkpoint(p)  # raises on a half file
            assert state["kind"] == "ramvo-checkpoint"
        else:
            assert TMP_NAME.match(p.name), f"unexpected file {p.name} in {ckpt_dir}"


def _assert_same_training(a: Path, b: Path) -> None:
    sa, sb = load_checkpoint(a), load_checkpoint(b)
    assert (sa["epoch"], sa["step"], sa["batch"]) == (sb["epoch"], sb["step"], sb["batch"])
    assert sa["model"].keys() == sb["model"].keys()
    for k in sa["model"]:
        assert torch.equal(sa["model"][k], sb["model"][k]), f"weights differ: {k}"
    assert [h["loss"] for h in sa["history"]] == [h["loss"] for h in sb["history"]]


@pytest.fixture(scope="module")
def reference(tiny_data: Path, cache_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run folder of an uninterrupted deterministic training with the options of ``_train_cmd``."""
    from ramvo.configs import get_config
    from ramvo.train.trainer import TrainOptions, train

    out = tmp_path_factory.mktemp("reference") / "run"
    train(get_config("ppo-256", tiny_overrides()),
          TrainOptions(data=tiny_data, split="synthetic", out=out, cache_dir=cache_dir, epochs=EPOCHS,
                       max_batches_per_epoch=BATCHES, deterministic=True, checkpoint_seconds=0, progress=False,
                       device="cpu"))
    return out


# ---------------------------------------------------------------- Ctrl-C


@pytest.mark.slow
def test_ctrl_c_saves_and_resume_is_exact(tiny_data, cache_dir, reference, tmp_path):
    out = tmp_path / "run"
    last = out / "checkpoints" / "last.pt"
    proc = _start(_train_cmd(tiny_data, cache_dir, out))
    assert _wait_for(lambda: last.exists(), proc, what="the first checkpoint"), proc.communicate()
    time.sleep(random.Random(7).uniform(0.1, 0.6))  # somewhere in the first epochs
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err, err
    saved = [line for line in err.splitlines() if "checkpoint saved to" in line]
    assert len(saved) == 1 and str(last) in saved[0] and "--resume" in saved[0], err
    state = load_checkpoint(last)
    assert state["step"] < EPOCHS * BATCHES
    _check_checkpoints(last.parent)

    proc2 = _run(_train_cmd(tiny_data, cache_dir, out, "--resume"))
    assert proc2.returncode == 0, proc2.stderr[-3000:]
    assert f"resumed {out} at epoch {state['epoch']}, batch {state['batch']}" in proc2.stderr
    _assert_same_training(reference / "checkpoints" / "last.pt", last)


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_inside_an_update(tiny_data, cache_dir, reference, tmp_path, monkeypatch, presses):
    """One Ctrl-C in an update stops after it; a second stops at once and keeps the previous checkpoint.

    Either way the checkpoint is a batch boundary, so the resumed run is exact.
    """
    from ramvo.configs import get_config
    from ramvo.train import step as S
    from ramvo.train import trainer as T

    calls = {"n": 0}
    real = S.ppo_refine

    def refine(*args, **kwargs):  # the PPO refinement of the 3rd update (epoch 2, batch 1)
        calls["n"] += 1
        if calls["n"] == 3:
            for _ in range(presses):
                os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)

    cfg = get_config("ppo-256", tiny_overrides())

    def opts(**kw):
        return T.TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / "run", cache_dir=cache_dir,
                              epochs=EPOCHS, max_batches_per_epoch=BATCHES, deterministic=True,
                              checkpoint_seconds=0, progress=False, device="cpu", **kw)

    monkeypatch.setattr(S, "ppo_refine", refine)
    with pytest.raises(KeyboardInterrupt):
        T.train(cfg, opts())
    monkeypatch.undo()
    last = tmp_path / "run" / "checkpoints" / "last.pt"
    state = load_checkpoint(last)
    assert (state["epoch"], state["batch"], state["step"]) == ((1, 1, 3) if presses == 1 else (1, 0, 2))
    # the CPU time of the epoch's batches before the interrupt is kept (0 at an epoch boundary)...
    carried = state["epoch_cpu_seconds"]
    assert (carried > 0) if presses == 1 else (carried == 0)
    T.train(cfg, opts(resume=True))
    _assert_same_training(reference / "checkpoints" / "last.pt", last)
    # ... and counted in the resumed epoch's cpu_seconds (what budget_cpu_s adds up)
    epoch2 = load_checkpoint(last)["history"][1]
    assert epoch2["epoch"] == 2 and epoch2["cpu_seconds"] >= carried


# ---------------------------------------------------------------- SIGKILL


@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_is_bit_identical(tiny_data, cache_dir, reference, tmp_path):
    rng = random.Random(20240613)
    out = tmp_path / "run"
    last = out / "checkpoints" / "last.pt"
    kills = []
    for attempt in range(3):
        before = _stamp(last)
        extra = ["--resume"] if last.exists() else []
        proc = _start(_train_cmd(tiny_data, cache_dir, out, *extra))
        # training has started once a checkpoint newer than the one we resumed from appears
        started = _wait_for(lambda: _stamp(last) not in (None, before), proc, what="a new checkpoint")
        delay = rng.uniform(0.0, 0.6)
        time.sleep(delay)
        finished = proc.poll() is not None
        err = _kill(proc)
        assert started, err[-3000:]
        _check_checkpoints(last.parent)
        state = load_checkpoint(last)
        kills.append((round(delay, 2), state["epoch"], state["batch"], finished))
        if state["epoch"] == EPOCHS:
            break
    proc = _run(_train_cmd(tiny_data, cache_dir, out, "--resume") if last.exists()
                else _train_cmd(tiny_data, cache_dir, out))
    assert proc.returncode == 0, (kills, proc.stderr[-3000:])
    _assert_same_training(reference / "checkpoints" / "last.pt", last)
    ref_best, best = load_checkpoint(reference / "checkpoints" / "best.pt"), load_checkpoint(last.parent / "best.pt")
    assert ref_best["epoch"] == best["epoch"]
    for k in ref_best["model"]:
        assert torch.equal(ref_best["model"][k], best["model"][k]), f"best.pt weights differ: {k}"
    assert sorted(p.name for p in last.parent.iterdir()) == ["best.pt", "last.pt"], "stale temp files were kept"
    lines = (out / "history.jsonl").read_text().splitlines()
    assert len(lines) == EPOCHS, lines
    print("kill points (delay s, epoch, batch, finished):", kills)
    assert any(not k[3] for k in kills), f"every kill came after the end of training: {kills}"


# ---------------------------------------------------------------- non-finite loss


def test_non_finite_loss_names_the_step(tiny_data, cache_dir, tmp_path):
    out = tmp_path / "run"
    # lr=1e30: the first update is finite (and checkpointed), the second loss is not
    cmd = cli_argv("train", "--config", "random-8", "--data", tiny_data, "--split", "synthetic", "--out", out,
                   "--cache", cache_dir, "--epochs", "1", "--no-progress", "--device", "cpu",
                   "--checkpoint-seconds", "0", *TINY, "--set", "lr=1e30")
    ckpt = out / "checkpoints" / "last.pt"
    refused(_run(cmd), "train", "non-finite loss", "at step 2 (epoch 1, batch 2)", f"checkpoint {ckpt} is kept")
    state = load_checkpoint(ckpt)
    assert state["step"] == 1
    assert all(bool(torch.isfinite(v).all()) for v in state["model"].values())


def test_non_finite_policy_is_a_clear_error(tiny_data, cache_dir, tmp_path):
    """NaN weights reach torch's Normal (which raises ValueError): still the non-finite TrainError.

    The PPO refinement of the first update already meets them: nothing is saved.
    """
    from ramvo.configs import get_config
    from ramvo.errors import TrainError
    from ramvo.train.trainer import TrainOptions, train

    cfg = get_config("ppo-256", tiny_overrides(lr=1e30))
    opts = TrainOptions(data=tiny_data, split="synthetic", out=tmp_path / "run", cache_dir=cache_dir,
                        progress=False, device="cpu", epochs=1, checkpoint_seconds=0)
    with pytest.raises(TrainError, match=r"non-finite PPO .* at step 1 \(epoch 1, batch 1\); no checkpoint was"):
        train(cfg, opts)
    assert not list((tmp_path / "run").rglob("*.pt"))


# ---------------------------------------------------------------- disk full


@pytest.mark.parametrize("where", ["torch.save", "os.replace"])
def test_disk_full_keeps_previous_checkpoint(tmp_path, monkeypatch, where):
    path = tmp_path / "last.pt"
    first = {"config": {}, "model": {"w": torch.arange(1000.0)}, "image_stats": {}, "target_stats": {}}
    save_checkpoint(path, first)
    good = path.read_bytes()

    def full_save(obj, f, *a, **k):
        with open(f, "wb") as fh:  # half a file, then the disk is full
            fh.write(good[: len(good) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def full_replace(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if where == "torch.save":
        monkeypatch.setattr(torch, "save", full_save)
    else:
        monkeypatch.setattr(os, "replace", full_replace)
    second = dict(first, model={"w": torch.zeros(1000)})
    with pytest.raises(RamvoError, match="No space left on device; the previous file .* was kept"):
        save_checkpoint(path, second)
    monkeypatch.undo()
    assert path.read_bytes() == good
    assert torch.equal(load_checkpoint(path)["model"]["w"], first["model"]["w"])
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"], "the temp file was left behind"


def test_disk_full_during_training_keeps_last_checkpoint(tiny_data, cache_dir, tmp_path, monkeypatch):
    from ramvo.configs import get_config
    from ramvo.train.trainer import TrainOptions, train

    cfg = get_config("random-1", tiny_overrides())
    opts = dict(data=tiny_data, split="synthetic", out=tmp_path / "run", cache_dir=cache_dir, progress=False,
                device="cpu", max_batches_per_epoch=2)
    res = train(cfg, TrainOptions(epochs=1, **opts))
    before = res.last_checkpoint.read_bytes()

    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(RamvoError, match=r"could not write .*(last|best)\.pt: No space left on device; the previous"):
        train(cfg, TrainOptions(epochs=2, resume=True, **opts))
    monkeypatch.undo()
    assert res.last_checkpoint.read_bytes() == before
    assert load_checkpoint(res.last_checkpoint)["epoch"] == 1
    assert not [p for p in res.last_checkpoint.parent.iterdir() if p.suffix == ".tmp"]


# ---------------------------------------------------------------- synth and prepare killed mid-way


def test_killed_synth_leaves_no_half_file(tmp_path):
    from ramvo.data.kitti import read_p0, read_times
    from ramvo.data.preprocess import load_gray
    from ramvo.trajectory import read_kitti

    out = tmp_path / "synth"
    image_dir = out / "sequences" / "00" / "image_0"
    proc = _start(cli_argv("synth", "--out", out, "--sequences", "00", "--frames", "40", "--workers", "1",
                           "--no-progress"))
    pngs = lambda: len(list(image_dir.glob("*.png"))) if image_dir.is_dir() else 0  # noqa: E731
    finished_early = not _wait_for(lambda: pngs() >= 3, proc, what="the first frames")
    _kill(proc)
    assert not finished_early, "synth finished before it could be killed"
    assert 0 < pngs() < 40
    for p in image_dir.iterdir():
        if p.suffix == ".png":
            img = load_gray(p)  # raises on a truncated PNG
            assert img.shape == (376, 1241), p
        else:
            assert TMP_NAME.match(p.name), p
    seq = out / "sequences" / "00"
    assert read_p0(seq / "calib.txt").shape == (3, 4)
    assert len(read_times(seq / "times.txt")) == 40
    assert len(read_kitti(out / "poses" / "00.txt")) == 40


def test_killed_prepare_leaves_no_half_cache(tiny_data, tmp_path):
    from ramvo.data.cache import dataset_cache_dir, open_cache
    from ramvo.errors import CacheError

    cache = tmp_path / "cache"
    base = dataset_cache_dir(tiny_data, cache)
    cmd = cli_argv("prepare", "--data", tiny_data, "--cache", cache, "--workers", "1", "--no-progress")
    proc = _start(cmd)
    _wait_for(lambda: (base / ".01.partial").exists() or (base / "01").exists(), proc, what="sequence 01")
    _kill(proc)
    for name in ("00", "01", "02"):
        try:
            cached = open_cache(tiny_data, name, cache)  # a final folder is always complete
        except CacheError:
            assert not (base / name / "manifest.json").exists()
        else:
            assert len(cached) == 12 and cached.frames[-1].any()
    proc2 = _run(cmd)  # and the next run finishes the job
    assert proc2.returncode == 0, proc2.stderr[-3000:]
    for name in ("00", "01", "02"):
        assert len(open_cache(tiny_data, name, cache)) == 12
