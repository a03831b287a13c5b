"""Shared fixtures and helpers.

* where the shared data is (the KITTI subset, the full ground truth, published
  predictions) and the markers that skip a test without it;
* ``ramvo`` on the command line, in a subprocess or in this process, and
  :func:`refused`, the check of a clean refusal (exit 1, one error line);
* a tiny synthetic dataset in the KITTI layout, small configs, and one tiny
  trained run for the whole session;
* a checkpoint that runs code when unpickled (it must never be loaded);
* torch's global settings restored after every test.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

# Tests use tiny models: one intra-op thread is as fast and avoids oversubscribing the
# CPU when the suite runs CLI subprocesses (inherited by them through the environment).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import cv2
import numpy as np
import pytest

from ramvo.geometry import vector_to_pose
from ramvo.trajectory import write_kitti

# ---------------------------------------------------------------- shared data

SHARED = Path(__file__).resolve().parents[2] / "shared"
KITTI = Path(os.environ.get("RAMVO_KITTI") or SHARED / "data" / "kitti")
"""The KITTI subset: frames 0-299 of 00, 02 and 05 and 0-159 of 07, with their poses
(``$RAMVO_KITTI``, or ``shared/data/kitti`` beside the checkout)."""
KITTI_POSES = SHARED / "data" / "kitti-poses"
"""The full ground-truth poses of KITTI's training sequences (``00.txt`` ... ``10.txt``)."""
PREDICTIONS = SHARED / "data" / "ramvo-authors-predictions"
"""The RAM-VO authors' published trajectories (``00_ppo_1024.txt`` ...)."""

needs_kitti = pytest.mark.skipif(
    not all((KITTI / "sequences" / s / "image_0").is_dir() for s in ("00", "02", "05", "07")),
    reason=f"the KITTI subset (sequences 00, 02, 05, 07) is not in {KITTI}; set RAMVO_KITTI",
)
needs_poses = pytest.mark.skipif(not KITTI_POSES.is_dir(), reason=f"no KITTI ground truth in {KITTI_POSES}")
needs_predictions = pytest.mark.skipif(not (PREDICTIONS.is_dir() and KITTI_POSES.is_dir()),
                                       reason=f"no published predictions in {PREDICTIONS}")


# ---------------------------------------------------------------- the command line


def cli_argv(*args: object) -> list[str]:
    """The argv of ``ramvo ARGS`` run with this interpreter (and this checkout)."""
    return [sys.executable, "-m", "ramvo", *map(str, args)]


def run_cli(*args: object, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``ramvo ARGS`` in a subprocess (which writes no ``.pyc`` files)."""
    return subprocess.run(cli_argv(*args), capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}, check=False)


def run_here(*args: object) -> subprocess.CompletedProcess[str]:
    """``ramvo ARGS`` in this process, returned as :func:`run_cli` returns it: the exit status,
    stdout, and stderr with what a fresh process would print there (the CLI's log lines at INFO,
    its warnings, each warning shown again). Seconds faster than a subprocess, which imports torch
    anew; what only a process shows (output of C libraries, the interpreter's own traceback) needs
    :func:`run_cli`."""
    import contextlib
    import io
    import logging
    import warnings

    from ramvo.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    mine = logging.StreamHandler(err)
    mine.setFormatter(logging.Formatter("%(message)s"))
    root.addHandler(mine)
    root.setLevel(logging.INFO)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
            warnings.simplefilter("default")
            rc = main(argv)
    finally:
        for h in [h for h in root.handlers if h not in handlers]:
            root.removeHandler(h)
        root.setLevel(level)
    return subprocess.CompletedProcess(argv, rc, out.getvalue(), err.getvalue())


def run_main(capsys: pytest.CaptureFixture[str], *args: object) -> subprocess.CompletedProcess[str]:
    """``ramvo ARGS`` in this process (``ramvo.cli.main``), its output captured by ``capsys``."""
    from ramvo.cli import main

    capsys.readouterr()
    argv = [str(a) for a in args]
    rc = main(argv)
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, rc, out, err)


def refused(proc: subprocess.CompletedProcess[str], command: str, *names: str, library_lines: int = 0) -> str:
    """Assert a clean refusal of ``ramvo COMMAND``: exit status 1, no traceback, stderr one
    ``ramvo COMMAND: error: ...`` line that contains each of ``names``; return that line.

    ``library_lines``: how many lines a library (OpenCV) may log before that line.
    """
    err = proc.stderr
    assert proc.returncode == 1, f"exit {proc.returncode}\nstdout: {proc.stdout[-800:]}\nstderr: {err[-2000:]}"
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert 1 <= len(lines) <= 1 + library_lines, err
    last = lines[-1]
    assert last.startswith(f"ramvo {command}: error: "), err
    for name in names:
        assert name in last, f"{name!r} not in {last!r}"
    return last


SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name: str) -> types.ModuleType:
    """``scripts/NAME.py`` imported as a module (its ``main`` not run)."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------- small datasets and configs


def run_history(run: Path) -> list[dict]:
    """A run's ``history.jsonl`` without its times: what two runs of one training share."""
    drop = ("cpu_seconds", "seconds", "wall_seconds", "time")
    return [{k: v for k, v in json.loads(line).items() if k not in drop and not k.endswith("_s")}
            for line in (run / "history.jsonl").read_text().splitlines()]


def tiny_overrides(**extra: object) -> list[str]:
    """Overrides that make any RAM-VO config small enough for unit tests."""
    base = {
        "hidden": 32,
        "glimpses": 3,
        "height": 96,
        "width": 320,
        "batch_size": 4,
        "num_workers": 0,
        "val_every": 1,
        "lr": 1e-3,
    }
    base.update(extra)
    return [f"{k}={v}" for k, v in base.items()]


P0_LINE = (
    "P0: 7.188560e+02 0 6.071928e+02 0 0 7.188560e+02 1.852157e+02 0 0 0 1 0\n"
    "P1: 7.188560e+02 0 6.071928e+02 -3.861448e+02 0 7.188560e+02 1.852157e+02 0 0 0 1 0\n"
)


def synthetic_poses(n: int, seed: int = 0) -> np.ndarray:
    """A smooth forward drive with small rotations: ``[n, 4, 4]``."""
    rng = np.random.default_rng(seed)
    steps = np.zeros((n - 1, 6))
    steps[:, :3] = rng.normal(0, 0.01, (n - 1, 3))
    steps[:, 3:] = rng.normal(0, 0.05, (n - 1, 3)) + [0.0, 0.0, 1.0]
    poses = [np.eye(4)]
    for T in vector_to_pose(steps):
        poses.append(poses[-1] @ T)
    return np.stack(poses)


def make_kitti(
    root: Path,
    name: str = "00",
    n: int = 6,
    size: tuple[int, int] = (124, 38),
    ext: str = ".png",
    poses: bool = True,
    times: bool = True,
    calib: bool = True,
    seed: int = 0,
) -> Path:
    """Write a small sequence of blurred noise in the KITTI layout under ``root``; return ``root``."""
    seq = root / "sequences" / name
    (seq / "image_0").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    w, h = size
    for i in range(n):
        img = cv2.GaussianBlur(rng.integers(0, 256, (h, w), dtype=np.uint8), (5, 5), 0)
        assert cv2.imwrite(str(seq / "image_0" / f"{i:06d}{ext}"), img)
    if calib:
        (seq / "calib.txt").write_text(P0_LINE)
    if times:
        (seq / "times.txt").write_text("".join(f"{i / 10:.6e}\n" for i in range(n)))
    if poses:
        (root / "poses").mkdir(exist_ok=True)
        write_kitti(root / "poses" / f"{name}.txt", synthetic_poses(n, seed))
    return root


def truncate(path: Path, keep: int = 60) -> None:
    """Cut an image file to its first ``keep`` bytes (a truncated download)."""
    path.write_bytes(path.read_bytes()[:keep])


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three synthetic sequences (00, 01 train; 02 val/test) of 12 frames each."""
    from ramvo.synth import synthesize

    root = tmp_path_factory.mktemp("tiny-synth")
    synthesize(root, ["00", "01", "02"], 12, seed=3, workers=1)
    return root


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("cache")


def _stamps(folder: Path) -> dict[Path, tuple[int, int]]:
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def tiny_run(tiny_data: Path, cache_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run folder of 1 epoch of ``ppo-256`` with :func:`tiny_overrides` on ``tiny_data``
    (1 batch; ``checkpoints/last.pt``, ``best.pt``, ``history.jsonl``, ``config.json``).

    Shared by the session: read it, or copy it (``shutil.copytree``) to write into it.
    A change to its files fails the session at the end.
    """
    from ramvo.configs import get_config
    from ramvo.train.trainer import TrainOptions, train

    out = tmp_path_factory.mktemp("tiny-run") / "run"
    train(get_config("ppo-256", tiny_overrides()),
          TrainOptions(data=tiny_data, split="synthetic", out=out, cache_dir=cache_dir, epochs=1,
                       max_batches_per_epoch=1, progress=False, device="cpu"))
    before = _stamps(out)
    yield out
    assert _stamps(out) == before, f"a test changed the shared run {out}: copy it to write into it"


def copy_run(run: Path, dst: Path) -> Path:
    """A copy of a run folder (to resume or change it); return the copy."""
    return Path(shutil.copytree(run, dst))


# ---------------------------------------------------------------- a checkpoint that must not be loaded


class _CreatesFile:
    """Unpickling this runs ``open(marker, "w")``: a stand-in for code execution."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def code_checkpoint(path: Path, marker: Path, state: dict | None = None) -> Path:
    """Save ``state`` (by default a bare ramvo header) with an object that creates ``marker``
    when unpickled: a checkpoint that runs code if anything loads it. Return ``path``."""
    import torch

    header = {"kind": "ramvo-checkpoint", "format_version": 1} if state is None else state
    torch.save({**header, "payload": _CreatesFile(str(marker))}, path)
    assert not marker.exists()
    return path


# ---------------------------------------------------------------- torch's global settings


@pytest.fixture(autouse=True)
def _torch_settings():
    """Restore torch's thread count and deterministic-algorithms flag after each test.

    Both are process-wide and change results in the last float digits: a test that
    sets them (``ramvo bench``, a deterministic training) must not change the
    trainings of the tests that follow, nor their match with a fresh process.
    """
    import torch

    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    yield
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    if torch.are_deterministic_algorithms_enabled() != deterministic:
        torch.use_deterministic_algorithms(deterministic)
