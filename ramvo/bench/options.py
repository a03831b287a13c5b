"""What ``ramvo bench`` measures and how long, and where its real frames come from."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import BenchError

KITTI_ENV = "RAMVO_KITTI"
"""The environment variable naming a KITTI-layout folder when ``--data`` is not given."""
NO_KITTI = f"no KITTI folder: give --data or set {KITTI_ENV}"
"""Why a row that would read KITTI frames reads generated ones."""


@dataclass(frozen=True)
class BenchOptions:
    """What to measure and how long."""

    threads: int | None = None
    """Intra-op threads of PyTorch, onnxruntime and OpenCV (default: the CPUs of this process)."""
    timing: bool = True
    """False: counts only (instant, no model is built)."""
    engines: tuple[str, ...] = ("torch",)
    """Inference engines to measure: "torch" and/or "onnx"."""
    overrides: tuple[str, ...] = ()
    """``key=value`` config overrides applied to every preset."""
    warmup: int = 3
    """Untimed calls before each timing."""
    latency_runs: int = 20
    """At least this many batch-1 runs..."""
    latency_seconds: float = 2.0
    """...and at least this long, unless ``max_seconds`` is reached first."""
    max_seconds: float = 15.0
    """Time limit of one timing loop (a slow model gets fewer runs, at least 3)."""
    throughput_batch: int = 64
    train_batch: int = 32
    train_steps: int = 5
    """Timed training steps (after one untimed)."""
    stream: bool = False
    """Also measure ``Odometry.step`` frames/s on real frames (decode included)."""
    stream_frames: int = 30
    isolate: bool = True
    """Measure each timed row in a fresh Python process (own peak memory)."""
    kitti_root: str | None = None
    """KITTI-layout folder with ``sequences/00/image_0`` (default: ``$RAMVO_KITTI``; with
    neither, the rows that read frames read generated ones and say so)."""

    def thread_count(self) -> int:
        if self.threads is not None:
            if self.threads < 1:
                raise BenchError(f"--threads must be at least 1, got {self.threads}")
            return self.threads
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            return os.cpu_count() or 1

    def root(self) -> Path | None:
        """The KITTI folder: :attr:`kitti_root`, else ``$RAMVO_KITTI``, else None."""
        root = self.kitti_root or os.environ.get(KITTI_ENV)
        return Path(root) if root else None


__all__ = ["BenchOptions", "KITTI_ENV", "NO_KITTI"]
