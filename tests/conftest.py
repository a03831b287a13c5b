"""Shared fixtures: a tiny synthetic dataset in the KITTI layout and small configs."""

from __future__ import annotations

import os
from pathlib import Path

# Tests use tiny models: one intra-op thread is as fast and avoids oversubscribing the
# CPU when the suite runs CLI subprocesses (inherited by them through the environment).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"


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
