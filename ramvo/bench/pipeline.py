"""``ramvo bench --pipeline``: ``ramvo predict`` end to end against the model alone.

For the bundled weights (or any checkpoint), each engine (torch, onnx) and each geometry
(learned; epipolar with RAM-VO's step; epipolar-ground, the road plane's step), on the same
frames:

- ``frames_s``: frames per second of :func:`ramvo.pipeline.run_predict`'s engine over the
  whole sequence (decoding, preprocessing and, for the epipolar engine, tracking in
  background threads ahead of the forward pass), the trajectory written;
- ``model_pairs_s``: pairs per second of the forward pass alone, on preprocessed pairs in
  batches of the same size, with the same threads;
- ``fraction``: ``frames_s / model_pairs_s``, how busy the pipeline keeps the model;
- ``cpu_ms``: the CPU milliseconds a frame of each stage costs, measured one stage at a
  time from one thread (the process's CPU time: OpenCV's worker threads included) (``decode``, ``preprocess``: resampling, resize, CLAHE and z-score,
  ``track``: KLT and the essential matrix, ``ground``: the road region's KLT tracks and its
  plane, ``forward``, ``write``). Their sum over the cores
  is the bound: with C cores no pipeline exceeds ``C * 1000 / sum`` frames a second.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from ..baselines.classical import estimate_motion
from ..data.camera import KITTI_CAMERA
from ..data.kitti import read_sequence
from ..data.preprocess import load_gray
from ..epipolar import EpipolarOdometry, EpipolarSettings
from ..pipeline import open_odometry
from ..sources import image_size, sequence_camera
from ..trajectory import save_trajectory
from .data import frame_files
from .options import BenchOptions

#: The logger of ramvo.predict, whose calibration line each prediction of the bench would repeat.
predict_log = logging.getLogger("ramvo.predict")

__all__ = ["bench_pipeline", "PIPELINE_FRAMES"]

PIPELINE_FRAMES = 160
"""Frames a pipeline row predicts (KITTI 07's shared excerpt has 160)."""


def _frames(options: BenchOptions, n: int, tmp: Path) -> tuple[list[Path], str, Any]:
    """Frame files (KITTI 07 or 00 from the bench's KITTI folder, else generated) and their camera."""
    root = options.root()
    for seq in ("07", "00"):
        if root is not None and (root / "sequences" / seq / "image_0").is_dir():
            s = read_sequence(root, seq)
            files = list(s.frames[:n])
            return files, f"KITTI {seq}", sequence_camera(s)
    paths, source = frame_files(n, None, tmp)
    size = image_size(paths[0])
    cam = KITTI_CAMERA if size == KITTI_CAMERA.size else None
    return list(paths), source, cam


def _thread_ms(fn: Any, items: Sequence[Any]) -> float:
    """CPU milliseconds of the process per item of ``fn(item)``, run on this thread while nothing else
    runs: OpenCV's own worker threads count too (tracking spreads over them)."""
    start = time.process_time()
    for item in items:
        fn(item)
    return 1000 * (time.process_time() - start) / max(1, len(items))


def _pairs_s(vo: Any, pairs: list[np.ndarray], reps: int = 3) -> float:
    """Pairs per second of the forward pass alone (one untimed batch first; ``reps + 1`` batches)."""
    vo._run(pairs)  # noqa: SLF001 - warm-up
    start = time.perf_counter()
    for _ in range(reps):
        vo._run(pairs)  # noqa: SLF001
    return reps * len(pairs) / (time.perf_counter() - start)


def bench_pipeline(options: BenchOptions, checkpoint: str = "kitti-subset", frames: int = PIPELINE_FRAMES,
                   geometries: Sequence[str] = ("learned", "epipolar", "epipolar-ground")) -> list[dict[str, Any]]:
    """The rows of ``ramvo bench --pipeline`` (see the module docstring)."""
    level = predict_log.level
    try:
        return _bench_pipeline(options, checkpoint, frames, geometries)
    finally:
        predict_log.setLevel(level)


def _bench_pipeline(options: BenchOptions, checkpoint: str, frames: int, geometries: Sequence[str]
                    ) -> list[dict[str, Any]]:
    threads = options.thread_count()
    model_threads = max(1, threads - 1)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        files, source, camera = _frames(options, frames, Path(tmp))
        for engine in options.engines:
            batch = 8
            sample = files[: min(24, len(files))]
            grays = [load_gray(p) for p in sample]
            # the model alone, with every thread (as the bench's model rows)
            torch.set_num_threads(threads)
            full = open_odometry(checkpoint, engine, camera=camera)
            full._gray(grays[0], 0)  # noqa: SLF001 - fixes the resampling, as prediction does
            predict_log.setLevel(logging.WARNING)  # its calibration line, said once above, not every run
            inputs = [full._prepare_gray(g) for g in grays]  # noqa: SLF001
            pairs = [np.stack([a, b]) for a, b in zip(inputs[:-1], inputs[1:])][:batch]
            model_pairs_s = _pairs_s(full, pairs)
            del full
            # the pipeline: the forward pass on one core less, the stages one at a time on this thread
            torch.set_num_threads(model_threads)
            vo = open_odometry(checkpoint, engine, camera=camera)
            stages = {"decode": _thread_ms(load_gray, sample)}
            vo.reset()
            vo._gray(grays[0], 0)  # noqa: SLF001
            stages["preprocess"] = _thread_ms(vo._prepare_gray, grays)  # noqa: SLF001
            cpu0 = time.process_time()
            pipeline_pairs_s = _pairs_s(vo, pairs)
            stages["forward"] = 1000 * (time.process_time() - cpu0) / (4 * len(pairs))
            if camera is not None:
                engine_e = EpipolarOdometry(vo, camera, EpipolarSettings(scale="ground"))
                tracker, ground = engine_e.tracker, engine_e.ground
                assert ground is not None
                motions: list[Any] = []
                stages["track"] = _thread_ms(
                    lambda ab: motions.append(estimate_motion(*tracker.track(*ab), tracker.K, engine_e.settings.tracking)),
                    list(zip(grays[:-1], grays[1:])))
                stages["ground"] = _thread_ms(lambda abm: ground.estimate(*abm),
                                              list(zip(grays[:-1], grays[1:], motions)))
            poses = np.tile(np.eye(4), (len(files), 1, 1))
            stages["write"] = _thread_ms(lambda _: save_trajectory(Path(tmp) / "t.txt", poses), [0]) / len(files)
            for geometry in geometries:
                if geometry != "learned" and camera is None:
                    continue
                scale = "ground" if geometry == "epipolar-ground" else "pair"
                runner: Any = EpipolarOdometry(vo, camera, EpipolarSettings(scale=scale)) if geometry != "learned" else vo
                runner.predict(files[:10])  # warm-up
                start = time.perf_counter()
                pred = runner.predict(files, batch_size=batch)
                save_trajectory(Path(tmp) / "t.txt", pred.poses)
                frames_s = len(files) / (time.perf_counter() - start)
                used = ["decode", "preprocess", "forward", "write"] + {
                    "epipolar": ["track"], "epipolar-ground": ["track", "ground"]}.get(geometry, [])
                cpu = {k: round(v, 3) for k, v in stages.items() if k in used}
                total = sum(cpu.values())
                rows.append({
                    "config": "predict", "engine": engine, "geometry": geometry, "checkpoint": checkpoint,
                    "frames": len(files), "source": source, "threads": threads, "model_threads": model_threads,
                    "frames_s": frames_s, "model_pairs_s": model_pairs_s, "fraction": frames_s / model_pairs_s,
                    "model_pairs_s_pipeline_threads": pipeline_pairs_s,
                    "cpu_ms": cpu, "cpu_bound_frames_s": threads * 1000.0 / total if total else None,
                })
    return rows
