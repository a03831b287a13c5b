"""One measured row each: a network config with one engine, classical VO, the data pipeline.

Every function here measures in the calling process; :mod:`ramvo.bench.run` calls them
in a fresh one per row.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import torch

from ..baselines.classical import ClassicalVO
from ..configs import RamvoConfig
from ..data.cache import CHUNK_SIZE
from ..data.preprocess import PreprocessSettings, load_gray, preprocess
from ..device import training_precision
from ..errors import BenchError
from ..export import OnnxModel, OnnxOdometry, max_abs_diff
from ..model.base import VOModel
from ..model.factory import build_model
from ..model.inference import fused
from ..predict import Odometry
from ..synth import synthesize
from ..train.step import HybridStep
from .counts import CLASSICAL, WHOLE_IMAGE_BATCHES, counts, resolve_config
from .data import (
    calibration,
    frame_files,
    generated_source,
    kitti_frames,
    neutral_stats,
    synthetic_frames,
)
from .options import BenchOptions
from .timing import matmul_gflops, matvec_gb_s, peak_rss_mb, time_calls

ENGINES = ("torch", "onnx")
"""Inference engines of the network rows: PyTorch eager, onnxruntime on the exported graph."""


def check_engine(engine: str) -> None:
    """A clear error for an engine that is not one of :data:`ENGINES`."""
    if engine not in ENGINES:
        raise BenchError(f"unknown engine {engine!r}; choose torch, onnx or both")


class TrainStep:
    """One full hybrid training step, timed: :class:`ramvo.train.step.HybridStep`, the
    code :meth:`ramvo.train.trainer.Trainer.train_step` runs, with the policy switched on
    (as after ``rl_start_epoch``)."""

    def __init__(self, model: VOModel, cfg: RamvoConfig) -> None:
        self.update = HybridStep(model.train(), cfg)

    def __call__(self, pair: torch.Tensor, target: torch.Tensor) -> float:
        return self.update(pair, target, rl_on=True)["loss"]


def _engine(model: VOModel, engine: str, threads: int) -> Callable[[torch.Tensor], Any]:
    """A callable ``pair -> output`` for the engine (the model's ``infer``: prediction's default)."""
    check_engine(engine)
    if engine == "onnx":
        return OnnxModel.from_model(model, threads)
    inference: Any = fused(model)  # what Odometry runs: the coarse glimpse encoders as one grouped stack

    def run(pair: torch.Tensor) -> Any:
        with torch.inference_mode():
            return inference.infer(pair)

    return run


def bench_row(name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    """Measure one network config with one engine in this process (see :mod:`ramvo.bench`)."""
    threads = options.thread_count()
    torch.set_num_threads(threads)
    cfg = resolve_config(name, options.overrides)
    if cfg is None:
        raise BenchError(f"{name!r} is not a network config; measure it with bench_classical")
    row: dict[str, Any] = {**counts(name, cfg), "engine": engine, "threads": threads}
    row["matmul_gflops"] = matmul_gflops(threads)
    row["matvec_gb_s"] = matvec_gb_s(threads, min(4 * row["params_total"], 1e9))
    batches = WHOLE_IMAGE_BATCHES if row["whole_image"] else {}
    tp_batch = batches.get("throughput", options.throughput_batch)
    train_batch = batches.get("train", options.train_batch)

    torch.manual_seed(cfg.seed)
    model = build_model(cfg).eval()
    # whole-image models run faster with channels-last activations (oneDNN, big maps);
    # RAM-VO keeps its own layout (channels-last patch CNNs)
    fmt = torch.channels_last if row["whole_image"] else torch.contiguous_format
    if row["whole_image"]:
        model = model.to(memory_format=fmt)
    run = _engine(model, engine, threads)
    if engine == "onnx":
        row["max_abs_diff"] = max_abs_diff(run, model)  # type: ignore[arg-type]

    g = torch.Generator().manual_seed(0)
    pair = torch.randn(1, 2, cfg.height, cfg.width, generator=g).contiguous(memory_format=fmt)
    lat = time_calls(lambda: run(pair), options.warmup, options.latency_runs,
                     options.latency_seconds, options.max_seconds)
    row.update(latency_ms=1000 * lat.median, latency_ms_min=1000 * lat.min,
               latency_ms_max=1000 * lat.max, latency_runs=lat.runs)
    row["floor_ms"] = row["gflop_per_pair"] / row["matmul_gflops"] * 1000
    row["fraction_of_floor"] = row["floor_ms"] / row["latency_ms"]
    row["memory_floor_ms"] = row["weight_mb_per_pair"] / 1000 / row["matvec_gb_s"] * 1000

    batch = torch.randn(tp_batch, 2, cfg.height, cfg.width, generator=g).contiguous(memory_format=fmt)
    tp = time_calls(partial(run, batch), warmup=1, min_runs=3, min_seconds=0.0,
                    max_seconds=options.max_seconds)
    row.update(throughput_pairs_s=tp_batch / tp.median, throughput_batch=tp_batch)
    del batch

    if options.stream:
        frames = options.stream_frames if not row["whole_image"] else max(4, options.stream_frames // 6)
        row["stream_frames_s"], row["stream_source"] = _stream(model, cfg, engine, run, frames, options)

    if engine == "torch":
        step = TrainStep(model, cfg)
        x = torch.randn(train_batch, 2, cfg.height, cfg.width, generator=g).contiguous(memory_format=fmt)
        y = torch.randn(train_batch, 6, generator=g)
        tr = time_calls(lambda: step(x, y), warmup=1, min_runs=options.train_steps,
                        min_seconds=0.0, max_seconds=options.max_seconds * 2)
        row.update(train_samples_s=train_batch / tr.median, train_batch=train_batch,
                   train_precision=training_precision(cfg.precision, "cpu"))
        model.eval()
    row["peak_rss_mb"] = peak_rss_mb()
    return row


def _stream(model: VOModel, cfg: RamvoConfig, engine: str, run: Any, n: int,
            options: BenchOptions) -> tuple[float, str]:
    """Frames/s of ``Odometry.step(path)`` over ``n`` frames (decode, preprocess, normalise,
    model, pose)."""
    image_stats, target_stats = neutral_stats()
    settings = PreprocessSettings(width=cfg.width, height=cfg.height)
    if engine == "onnx":
        vo: Odometry = OnnxOdometry(run, cfg, image_stats, target_stats, settings)
    else:
        vo = Odometry(model, cfg, image_stats, target_stats, settings)
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        paths, source = frame_files(n + 2, options.root(), Path(tmp))
        for p in paths[:2]:  # warm-up, and the first frame has no pair
            vo.step(p)
        start = time.perf_counter()
        for p in paths[2:]:
            vo.step(p)
        elapsed = time.perf_counter() - start
    return (len(paths) - 2) / elapsed, source


def bench_classical(options: BenchOptions, pairs: int = 20) -> dict[str, Any]:
    """Latency per pair of :class:`ramvo.baselines.classical.ClassicalVO` on frames at their
    original size (decoded beforehand), and its streaming rate with decoding."""
    threads = options.thread_count()
    cv2.setNumThreads(threads)
    row: dict[str, Any] = {**counts(CLASSICAL, None), "engine": "opencv", "threads": threads}
    root = options.root()
    paths = kitti_frames(root)[:pairs + 1]
    if root is not None and paths:
        frames = [load_gray(p) for p in paths]
        calib = calibration(root / "sequences" / "00" / "calib.txt", frames[0].shape)
        row["frames"] = f"KITTI 00 {frames[0].shape[1]}x{frames[0].shape[0]}"
    else:
        frames = synthetic_frames(pairs + 1)
        calib = calibration(None, frames[0].shape)
        row["frames"] = generated_source(root, f"synthetic {frames[0].shape[1]}x{frames[0].shape[0]}")
    vo = ClassicalVO(calib)
    vo.run(frames[:2])  # warm-up
    times = []
    for a, b in zip(frames[:-1], frames[1:]):
        t0 = time.perf_counter()
        vo.run([a, b])
        times.append(time.perf_counter() - t0)
    row.update(latency_ms=1000 * statistics.median(times), latency_ms_min=1000 * min(times),
               latency_ms_max=1000 * max(times), latency_runs=len(times))
    if options.stream:
        with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
            files, src = frame_files(min(options.stream_frames, pairs) + 1, root, Path(tmp))
            start = time.perf_counter()
            vo.run(files)  # decodes every file, tracks every pair
            row["stream_frames_s"] = len(files) / (time.perf_counter() - start)
            row["stream_source"] = src
    row["peak_rss_mb"] = peak_rss_mb()
    return row


def _preprocess_chunk(paths: list[str], settings: dict[str, Any]) -> int:
    """Decode and preprocess ``paths`` (one worker's share); returns a checksum."""
    s = PreprocessSettings.from_dict(settings)
    return sum(int(preprocess(load_gray(p), s)[0, 0]) for p in paths)


def bench_preprocess(options: BenchOptions, frames: int = 240, repeats: int = 2,
                     workers: Sequence[int] = (1, 2)) -> list[dict[str, Any]]:
    """Frames/s of decode + preprocessing (grayscale, resize, CLAHE) as ``ramvo prepare``
    does it: chunks of frames over worker threads."""
    settings = PreprocessSettings().to_dict()
    root = options.root()
    count = frames if kitti_frames(root) else min(frames, 60)  # generated frames: written first
    rows = []
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        paths, source = frame_files(count, root, Path(tmp))
        files = [str(p) for p in paths]
        size = max(1, min(CHUNK_SIZE, math.ceil(len(files) / max(workers))))
        chunks = [files[i:i + size] for i in range(0, len(files), size)]
        for n in workers:
            with ThreadPoolExecutor(max_workers=n) as pool:
                list(pool.map(_preprocess_chunk, chunks[:n], [settings] * n))  # start-up
                best = 0.0
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    list(pool.map(_preprocess_chunk, chunks, [settings] * len(chunks)))
                    best = max(best, len(files) / (time.perf_counter() - t0))
            rows.append({"config": "preprocess", "engine": "opencv", "workers": n,
                         "frames_s": best, "frames": len(files), "source": source})
    return rows


def bench_synth(frames: int = 12) -> dict[str, Any]:
    """Frames/s of :func:`ramvo.synth.synthesize` (one worker, world building included)."""
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        start = time.perf_counter()
        synthesize(tmp, ["00"], frames, seed=0, workers=1)
        frames_s = frames / (time.perf_counter() - start)
    return {"config": "synth", "engine": "numpy", "workers": 1, "frames": frames, "frames_s": frames_s}


__all__ = ["ENGINES", "check_engine", "TrainStep", "bench_row", "bench_classical", "bench_preprocess",
           "bench_synth"]
