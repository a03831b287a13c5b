"""What RAM-VO costs, next to its baselines, measured on this machine.

For each config (a preset name, ``deepvo`` or ``classical``) and engine
(``torch``: PyTorch eager under inference mode; ``onnx``: onnxruntime on the
exported graph) :func:`run_bench` returns one row (a dict) with

===================== =========================================================
``params``            the paper's parameter count (glimpse + core + regressor)
``params_total``      every parameter (locator and baseliner included)
``macs_per_pair``     multiply-accumulates of one deterministic forward
``gflop_per_pair``    ``2 * macs_per_pair / 1e9``
``data_fraction``     fraction of the input pixels read (1.0 for full-image models)
``latency_ms``        batch 1, median over >= 20 runs after warm-up (with
                      ``latency_ms_min``, ``latency_ms_max``, ``latency_runs``)
``throughput_pairs_s`` pairs/s at batch ``throughput_batch`` (64; smaller for deepvo)
``train_samples_s``   samples/s of one full hybrid training step at batch
                      ``train_batch`` (32; smaller for deepvo): forward, both
                      losses, backward, both optimizer steps, PPO refinement
``peak_rss_mb``       peak resident memory of the process that measured the row
``matmul_gflops``     achieved float32 GFLOP/s of a 2048^3 matmul, same threads
``floor_ms``          ``gflop_per_pair / matmul_gflops * 1000``: the latency if
                      the model ran at matmul speed
``fraction_of_floor`` ``floor_ms / latency_ms``
``weight_mb_per_pair`` MB of weights one batch-1 forward reads (each layer call
                      reads its weights: T times per pair for RAM-VO's glimpse
                      network and LSTMs)
``matvec_gb_s``       achieved GB/s of batch-1 matrix-vector products cycling
                      through a working set of the model's size, same threads
``memory_floor_ms``   ``weight_mb_per_pair / matvec_gb_s``: the latency if the
                      weights streamed at that rate. At batch 1 the larger of
                      the two floors bounds the latency (ppo-1024's LSTMs make
                      it memory-bound)
``stream_frames_s``   (``stream``) frames/s of :meth:`ramvo.predict.Odometry.step`
                      on real KITTI frames, decoding and preprocessing included
===================== =========================================================

Every timed row is measured in its own Python process (``isolate``), so its
peak memory is its own and one config cannot leave caches or allocator state
to the next. Timings are medians of repeated runs, but on a shared machine
compare rows of one run only, as ratios.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from .errors import BenchError, RamvoError

log = logging.getLogger(__name__)

__all__ = [
    "BenchOptions",
    "Timing",
    "time_calls",
    "matmul_gflops",
    "matvec_gb_s",
    "resolve_config",
    "counts",
    "TrainStep",
    "bench_row",
    "bench_classical",
    "bench_preprocess",
    "bench_synth",
    "run_bench",
    "format_table",
    "KITTI_ROOT",
    "BASELINE_BATCHES",
]

KITTI_ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "kitti"
"""Where the shared KITTI frames live in this workspace (``sequences/00/image_0``)."""
CLASSICAL = "classical"
"""The OpenCV baseline's name on the command line."""
DEEPVO = "deepvo"
"""The DeepVO preset's name."""
BASELINE_BATCHES: dict[str, dict[str, int]] = {"deepvo": {"throughput": 4, "train": 2}}
"""Smaller batches for full-image models (by ``cfg.model``): DeepVO's conv1 output
alone is 28 MB per pair at 1200 x 360 (0.9 GB at batch 32, kept for the backward),
its 494M parameters take 8 GB with their gradients and Adam's state, and one
pair takes about a second: batch 4 for throughput, 2 for training."""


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
    """KITTI-layout folder with ``sequences/00/image_0`` (default :data:`KITTI_ROOT`)."""

    def thread_count(self) -> int:
        if self.threads is not None:
            if self.threads < 1:
                raise BenchError(f"--threads must be at least 1, got {self.threads}")
            return self.threads
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            return os.cpu_count() or 1

    def root(self) -> Path:
        return Path(self.kitti_root) if self.kitti_root else KITTI_ROOT


# ---------------------------------------------------------------------- timing


@dataclass(frozen=True)
class Timing:
    """Seconds per call: median, min, max over ``runs`` calls."""

    median: float
    min: float
    max: float
    runs: int


def time_calls(fn: Callable[[], Any], warmup: int = 3, min_runs: int = 20,
               min_seconds: float = 2.0, max_seconds: float = 15.0,
               max_runs: int = 10_000) -> Timing:
    """Time ``fn()``: ``warmup`` untimed calls, then at least ``min_runs`` calls and
    ``min_seconds`` in all, stopping at ``max_seconds`` (but never below 3 calls)."""
    for _ in range(warmup):
        fn()
    times: list[float] = []
    start = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        elapsed = time.perf_counter() - start
        if len(times) >= max_runs:
            break
        if len(times) >= 3 and elapsed >= max_seconds:
            break
        if len(times) >= min_runs and elapsed >= min_seconds:
            break
    return Timing(statistics.median(times), min(times), max(times), len(times))


def matmul_gflops(threads: int, n: int = 2048, runs: int = 10) -> float:
    """Achieved float32 GFLOP/s of an ``n``^3 matmul with ``threads`` threads (median of runs)."""
    import torch

    torch.set_num_threads(threads)
    g = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=g)
    b = torch.randn(n, n, generator=g)
    out = torch.empty(n, n)
    t = time_calls(lambda: torch.mm(a, b, out=out), warmup=2, min_runs=runs, min_seconds=0.0,
                   max_seconds=10.0)
    return 2.0 * n**3 / t.median / 1e9


def matvec_gb_s(threads: int, working_set_bytes: float, runs: int = 10) -> float:
    """Achieved GB/s of batch-1 float32 matrix-vector products that cycle through
    ``working_set_bytes`` of weights (4096 x 1024 matrices, at least one), ``threads`` threads.

    A batch-1 forward reads every weight of each layer it calls; this is the rate
    at which this machine streams a working set of the model's size.
    """
    import torch
    import torch.nn.functional as F

    torch.set_num_threads(threads)
    rows, cols = 4096, 1024  # 16 MB each
    count = max(1, round(working_set_bytes / (4 * rows * cols)))
    g = torch.Generator().manual_seed(0)
    mats = [torch.randn(rows, cols, generator=g) for _ in range(count)]
    x = torch.randn(1, cols, generator=g)

    def sweep() -> None:
        for m in mats:
            F.linear(x, m)

    t = time_calls(sweep, warmup=2, min_runs=runs, min_seconds=0.0, max_seconds=10.0)
    return count * 4 * rows * cols / t.median / 1e9


def _peak_rss_mb() -> float:
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 1024.0**2


# ---------------------------------------------------------------------- configs


def resolve_config(name: str, overrides: Sequence[str] = ()) -> Any:
    """The :class:`RamvoConfig` of ``name`` (a preset or ``deepvo``); :data:`CLASSICAL` gives None.

    Raises :class:`BenchError` when ``deepvo`` is asked for but this install
    has no DeepVO preset or model yet.
    """
    from .configs import PRESETS, get_config

    if name == CLASSICAL:
        if overrides:
            raise BenchError("--set applies to network configs; 'classical' takes no overrides")
        return None
    if name == DEEPVO and DEEPVO not in PRESETS:
        raise BenchError(
            "config 'deepvo' is not available in this install: ramvo.configs.PRESETS has no "
            "'deepvo' preset yet (add it, with model=deepvo), so the DeepVO baseline cannot be "
            "measured; run the other configs without --config deepvo"
        )
    cfg = get_config(name, overrides)
    if cfg.model == "deepvo":
        try:
            import ramvo.model.deepvo  # noqa: F401
        except ImportError as exc:
            raise BenchError(f"config {name!r} needs the DeepVO model (ramvo.model.deepvo), "
                             f"which cannot be imported: {exc}") from None
    return cfg


def counts(name: str, cfg: Any) -> dict[str, Any]:
    """Parameter counts, MACs, GFLOP and data fraction of one config (no model is built)."""
    if cfg is None:  # classical VO: no learned parameters, reads every pixel
        return {"config": name, "model": CLASSICAL, "params": 0, "params_total": 0,
                "macs_per_pair": None, "gflop_per_pair": None, "weight_mb_per_pair": None,
                "data_fraction": 1.0}
    if cfg.model == "deepvo":
        from .model.deepvo import deepvo_macs, deepvo_param_count

        params = deepvo_param_count(cfg, uncertainty=cfg.uncertainty)
        macs = deepvo_macs(cfg, uncertainty=cfg.uncertainty)
        row = {"params": params, "params_total": params, "data_fraction": 1.0}
    else:
        from .model.cost import data_fraction, macs_per_pair, param_counts

        row = dict(param_counts(cfg))
        macs = macs_per_pair(cfg)
        row["data_fraction"] = data_fraction(cfg)
    from .model.cost import weight_bytes_per_pair

    return {"config": name, "model": cfg.model, **row, "macs_per_pair": macs,
            "gflop_per_pair": 2 * macs / 1e9, "weight_mb_per_pair": weight_bytes_per_pair(cfg) / 1e6}


# ---------------------------------------------------------------------- training


class TrainStep:
    """One full hybrid training step, timed: :class:`ramvo.train.step.HybridStep`, the
    code :meth:`ramvo.train.trainer.Trainer.train_step` runs, with the policy switched on
    (as after ``rl_start_epoch``)."""

    def __init__(self, model: Any, cfg: Any) -> None:
        from .train.step import HybridStep

        self.update = HybridStep(model.train(), cfg)

    def __call__(self, pair: Any, target: Any) -> float:
        return self.update(pair, target, rl_on=True)["loss"]


# ---------------------------------------------------------------------- frames


def kitti_frames(root: Path, sequence: str = "00") -> list[Path]:
    """The frame files of ``root/sequences/<sequence>/image_0`` (empty if absent)."""
    folder = root / "sequences" / sequence / "image_0"
    if not folder.is_dir():
        return []
    from .data.kitti import read_image_folder

    try:
        return list(read_image_folder(folder))
    except RamvoError:
        return []


def synthetic_frames(n: int, height: int = 376, width: int = 1241, seed: int = 0) -> list[Any]:
    """``n`` uint8 frames of a smooth random texture sliding sideways (KITTI's size), for
    when no real frames are at hand: trackable corners, some parallax."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(seed)
    big = rng.integers(0, 256, size=(height + 64, width + 3 * n + 64), dtype=np.uint8)
    big = cv2.GaussianBlur(big, (0, 0), 2.0)
    big = cv2.normalize(big, None, 0, 255, cv2.NORM_MINMAX)
    return [np.ascontiguousarray(big[32:32 + height, 32 + 3 * k:32 + 3 * k + width])
            for k in range(n)]


def frame_files(n: int, root: Path, workdir: Path) -> tuple[list[Path], str]:
    """``n`` frame files: the first KITTI 00 frames when present, else generated PNGs
    written to ``workdir``. Returns the files and a description of the source."""
    import cv2

    real = kitti_frames(root)[:n]
    if real:
        kinds = ",".join(sorted({p.suffix.lstrip(".") for p in real}))
        return real, f"KITTI 00 ({kinds})"
    paths = []
    for k, img in enumerate(synthetic_frames(n)):
        p = workdir / f"{k:06d}.png"
        cv2.imwrite(str(p), img)
        paths.append(p)
    return paths, "generated png"


# ---------------------------------------------------------------------- one row


def _stats() -> tuple[Any, Any]:
    """Neutral normalisation statistics for timing an untrained model."""
    import numpy as np

    from .data.preprocess import ImageStats
    from .data.targets import TargetStats

    return ImageStats(mean=100.0, std=60.0), TargetStats(mean=np.zeros(6), std=np.ones(6))


def _engine(model: Any, cfg: Any, engine: str, threads: int) -> Callable[[Any], Any]:
    """A callable ``pair -> output`` for the engine (the model's ``infer``: prediction's default)."""
    import torch

    if engine == "onnx":
        from .export import OnnxModel

        return OnnxModel.from_model(model, threads)
    if engine != "torch":
        raise BenchError(f"unknown engine {engine!r}; choose torch, onnx or both")
    from .model.inference import fused

    model = fused(model)  # what Odometry runs: the coarse glimpse encoders as one grouped stack

    def run(pair: Any) -> Any:
        with torch.inference_mode():
            return model.infer(pair)

    return run


def _channels_last(cfg: Any) -> bool:
    """Full-image models run faster with channels-last activations (oneDNN, big maps)."""
    return cfg.model == "deepvo"


def bench_row(name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    """Measure one network config with one engine in this process (see the module docstring)."""
    import torch

    threads = options.thread_count()
    torch.set_num_threads(threads)
    cfg = resolve_config(name, options.overrides)
    row: dict[str, Any] = {**counts(name, cfg), "engine": engine, "threads": threads}
    row["matmul_gflops"] = matmul_gflops(threads)
    row["matvec_gb_s"] = matvec_gb_s(threads, min(4 * row["params_total"], 1e9))
    batches = BASELINE_BATCHES.get(cfg.model, {})
    tp_batch = batches.get("throughput", options.throughput_batch)
    train_batch = batches.get("train", options.train_batch)

    from .model.factory import build_model

    torch.manual_seed(cfg.seed)
    model = build_model(cfg).eval()
    fmt = torch.channels_last if _channels_last(cfg) else torch.contiguous_format
    if _channels_last(cfg):  # RAM-VO keeps its own layout (channels-last patch CNNs)
        model = model.to(memory_format=fmt)
    run = _engine(model, cfg, engine, threads)
    if engine == "onnx":
        from .export import max_abs_diff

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
    tp = time_calls(lambda: run(batch), warmup=1, min_runs=3, min_seconds=0.0,
                    max_seconds=options.max_seconds)
    row.update(throughput_pairs_s=tp_batch / tp.median, throughput_batch=tp_batch)
    del batch

    if options.stream:
        row["stream_frames_s"], row["stream_source"] = _stream(model, cfg, engine, threads,
                                                               options, run)

    if engine == "torch":
        step = TrainStep(model, cfg)
        x = torch.randn(train_batch, 2, cfg.height, cfg.width, generator=g).contiguous(memory_format=fmt)
        y = torch.randn(train_batch, 6, generator=g)
        tr = time_calls(lambda: step(x, y), warmup=1, min_runs=options.train_steps,
                        min_seconds=0.0, max_seconds=options.max_seconds * 2)
        row.update(train_samples_s=train_batch / tr.median, train_batch=train_batch)
        model.eval()
    row["peak_rss_mb"] = _peak_rss_mb()
    return row


def _stream(model: Any, cfg: Any, engine: str, threads: int, options: BenchOptions,
            run: Any) -> tuple[float, str]:
    """Frames/s of ``Odometry.step(path)`` (decode, preprocess, normalise, model, pose)."""
    from .data.preprocess import PreprocessSettings
    from .predict import Odometry

    image_stats, target_stats = _stats()
    settings = PreprocessSettings(width=cfg.width, height=cfg.height)
    if engine == "onnx":
        from .export import OnnxOdometry

        vo: Odometry = OnnxOdometry(run, cfg, image_stats, target_stats, settings)
    else:
        vo = Odometry(model, cfg, image_stats, target_stats, settings)
    n = options.stream_frames if cfg.model == "ramvo" else max(4, options.stream_frames // 6)
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        paths, source = frame_files(n + 2, options.root(), Path(tmp))
        for p in paths[:2]:  # warm-up, and the first frame has no pair
            vo.step(p)
        start = time.perf_counter()
        for p in paths[2:]:
            vo.step(p)
        elapsed = time.perf_counter() - start
    return (len(paths) - 2) / elapsed, source


# ---------------------------------------------------------------------- classical


def bench_classical(options: BenchOptions, pairs: int = 20) -> dict[str, Any]:
    """Latency per pair of :class:`ramvo.baselines.classical.ClassicalVO` on frames at their
    original size (decoded beforehand), and its streaming rate with decoding."""
    import cv2

    from .baselines.classical import ClassicalVO
    from .data.preprocess import load_gray

    threads = options.thread_count()
    cv2.setNumThreads(threads)
    row: dict[str, Any] = {**counts(CLASSICAL, None), "engine": "opencv", "threads": threads}
    root = options.root()
    paths = kitti_frames(root)[:pairs + 1]
    if paths:
        frames = [load_gray(p) for p in paths]
        source = "KITTI 00"
        calib_path = root / "sequences" / "00" / "calib.txt"
    else:
        frames = synthetic_frames(pairs + 1)
        source = "synthetic"
        calib_path = None
    calib = _calib(calib_path, frames[0].shape)
    vo = ClassicalVO(calib)
    row["frames"] = f"{source} {frames[0].shape[1]}x{frames[0].shape[0]}"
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
    row["peak_rss_mb"] = _peak_rss_mb()
    return row


def _calib(path: Path | None, shape: tuple[int, ...]) -> Any:
    import numpy as np

    if path is not None and path.is_file():
        from .data.kitti import read_calib

        return read_calib(path)
    h, w = shape[:2]
    return np.array([[718.856, 0.0, w / 2], [0.0, 718.856, h / 2], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------- data


def _preprocess_chunk(paths: list[str], settings: dict[str, Any]) -> int:
    """Decode and preprocess ``paths`` (one worker's share); returns a checksum."""
    from .data.preprocess import PreprocessSettings, load_gray, preprocess

    s = PreprocessSettings.from_dict(settings)
    return sum(int(preprocess(load_gray(p), s)[0, 0]) for p in paths)


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)


def bench_preprocess(options: BenchOptions, frames: int = 240, repeats: int = 2,
                     workers: Sequence[int] = (1, 2)) -> list[dict[str, Any]]:
    """Frames/s of decode + preprocessing (grayscale, resize, CLAHE) as ``ramvo prepare``
    does it: chunks of frames over worker processes (one OpenCV thread each)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    try:
        from .data.cache import CHUNK_SIZE
    except ImportError:  # pragma: no cover - the cache module is optional here
        CHUNK_SIZE = 64
    from .data.preprocess import PreprocessSettings

    settings = PreprocessSettings().to_dict()
    rows = []
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        real = kitti_frames(options.root())[:frames]
        paths, source = (real, "KITTI 00 webp") if real else frame_files(min(frames, 60),
                                                                          options.root(), Path(tmp))
        files = [str(p) for p in paths]
        size = max(1, min(CHUNK_SIZE, math.ceil(len(files) / max(workers))))
        chunks = [files[i:i + size] for i in range(0, len(files), size)]
        ctx = multiprocessing.get_context("forkserver" if sys.platform != "win32" else "spawn")
        for n in workers:
            with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker) as pool:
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
    row: dict[str, Any] = {"config": "synth", "engine": "numpy", "workers": 1, "frames": frames}
    try:
        from .synth import synthesize
    except ImportError as exc:
        row["error"] = f"ramvo.synth is not available: {exc}"
        return row
    with tempfile.TemporaryDirectory(prefix="ramvo-bench-") as tmp:
        start = time.perf_counter()
        synthesize(tmp, ["00"], frames, seed=0, workers=1)
        row["frames_s"] = frames / (time.perf_counter() - start)
    return row


# ---------------------------------------------------------------------- driver


def _isolated(kind: str, name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    """Run :func:`_measure` in a fresh interpreter; its row comes back as JSON."""
    threads = str(options.thread_count())
    env = dict(os.environ, OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
    request = json.dumps({"kind": kind, "name": name, "engine": engine,
                          "options": dataclasses.asdict(options)})
    proc = subprocess.run([sys.executable, "-c", "from ramvo.bench import _worker; _worker()"],
                          input=request, capture_output=True, text=True, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode == 0 and lines:
        return json.loads(lines[-1])
    reason = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    if proc.returncode < 0:
        reason = f"killed by signal {-proc.returncode} (out of memory?)"
    return {"config": name, "engine": engine, "error": reason}


def _measure(kind: str, name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    try:
        if kind == CLASSICAL:
            return bench_classical(options)
        return bench_row(name, engine, options)
    except (RamvoError, RuntimeError, MemoryError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return {"config": name, "engine": engine, "error": first}


def _worker() -> None:
    """Entry point of an isolated measurement: a JSON request on stdin, a JSON row on stdout."""
    request = json.loads(sys.stdin.read())
    opts = dict(request["options"])
    for key in ("engines", "overrides"):
        opts[key] = tuple(opts[key])
    options = BenchOptions(**opts)
    row = _measure(request["kind"], request["name"], request["engine"], options)
    sys.stdout.write(json.dumps(row) + "\n")


def run_bench(names: Iterable[str], options: BenchOptions = BenchOptions(),
              preprocess: bool = False, synth: bool = False,
              progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Measure every config with every engine; returns the rows (see the module docstring).

    Every name is resolved before anything is measured, so an unknown config
    (or a missing DeepVO) fails at once.
    """
    names = list(dict.fromkeys(names))
    if not names and not (preprocess or synth):
        raise BenchError("nothing to measure: give at least one --config (or --preprocess, --synth)")
    for engine in options.engines:
        if engine not in ("torch", "onnx"):
            raise BenchError(f"unknown engine {engine!r}; choose torch, onnx or both")
    configs = {name: resolve_config(name, options.overrides) for name in names}
    note = progress or (lambda message: None)
    rows: list[dict[str, Any]] = []
    for name, cfg in configs.items():
        engines: Sequence[str] = ("opencv",) if cfg is None else options.engines
        for engine in engines:
            if not options.timing:
                rows.append({**counts(name, cfg), "engine": engine})
                continue
            note(f"measuring {name} ({engine})")
            kind = CLASSICAL if cfg is None else "network"
            if options.isolate:
                row = _isolated(kind, name, engine, options)
            else:
                row = _measure(kind, name, engine, options)
            if "error" in row:
                row = {**counts(name, cfg), **row}
            rows.append(row)
    if preprocess:
        note("measuring preprocessing")
        rows += bench_preprocess(options)
    if synth:
        note("measuring synthesis")
        rows.append(bench_synth())
    return rows


# ---------------------------------------------------------------------- table


def _num(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, fmt)


def _params(n: Any) -> str:
    if n is None:
        return "-"
    return f"{n / 1e6:.2f}M" if n >= 1e5 else str(n)


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as a readable text table, the data rows after it, and the latency ratios."""
    models = [r for r in rows if r.get("config") not in ("preprocess", "synth")]
    data = [r for r in rows if r.get("config") in ("preprocess", "synth")]
    lines: list[str] = []
    if models:
        head = ["config", "engine", "params", "GFLOP", "data%", "lat ms", "min-max ms",
                "floor ms", "floor%", "MB/pair", "mem floor ms", "pairs/s", "train/s", "stream f/s",
                "RSS MB", "mm GF/s", "mv GB/s"]
        table = [head]
        for r in models:
            lat_range = (f"{_num(r.get('latency_ms_min'), '.1f')}-{_num(r.get('latency_ms_max'), '.1f')}"
                         if r.get("latency_ms_min") is not None else "-")
            pairs = _num(r.get("throughput_pairs_s"), ".1f")
            if r.get("throughput_batch") is not None:
                pairs += f" @{r['throughput_batch']}"
            train = _num(r.get("train_samples_s"), ".1f")
            if r.get("train_batch") is not None:
                train += f" @{r['train_batch']}"
            frac = r.get("fraction_of_floor")
            table.append([
                str(r.get("config")), str(r.get("engine", "-")), _params(r.get("params")),
                _num(r.get("gflop_per_pair"), ".3f"),
                _num(100 * r["data_fraction"] if r.get("data_fraction") is not None else None, ".1f"),
                _num(r.get("latency_ms"), ".2f"), lat_range, _num(r.get("floor_ms"), ".2f"),
                _num(100 * frac if frac is not None else None, ".0f"),
                _num(r.get("weight_mb_per_pair"), ".1f"), _num(r.get("memory_floor_ms"), ".2f"),
                pairs, train,
                _num(r.get("stream_frames_s"), ".1f"), _num(r.get("peak_rss_mb"), ".0f"),
                _num(r.get("matmul_gflops"), ".0f"), _num(r.get("matvec_gb_s"), ".1f"),
            ])
        keep = [i for i in range(len(head)) if i < 2 or any(row[i] != "-" for row in table[1:])]
        table = [[row[i] for i in keep] for row in table]
        widths = [max(len(row[i]) for row in table) for i in range(len(keep))]
        for k, row in enumerate(table):
            cells = [c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))]
            lines.append("  ".join(cells).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        notes = [f"{r['config']} ({r.get('engine')}): {r['error']}" for r in models if r.get("error")]
        notes += [f"{r['config']} ({r.get('engine')}): frames {r['frames']}" for r in models
                  if r.get("frames")]
        notes += [f"{r['config']} ({r.get('engine')}): max |onnx - torch| = {r['max_abs_diff']:.1e}"
                  for r in models if r.get("max_abs_diff") is not None]
        lines += _ratios(models)
        if notes:
            lines.append("")
            lines += notes
    if data:
        lines.append("")
        lines.append("data pipeline (frames/s):")
        for r in data:
            if r.get("error"):
                lines.append(f"  {r['config']}: {r['error']}")
            else:
                src = f", {r['source']}" if r.get("source") else ""
                lines.append(f"  {r['config']:<10} {r['workers']} worker(s)  "
                             f"{_num(r.get('frames_s'), '8.1f')}  ({r['frames']} frames{src})")
    return "\n".join(lines)


def _ratios(models: Sequence[dict[str, Any]]) -> list[str]:
    """Best batch-1 latency of every RAM-VO config against every baseline's best."""
    best: dict[str, tuple[float, str, float | None]] = {}
    for r in models:
        lat = r.get("latency_ms")
        if lat is None:
            continue
        name = str(r["config"])
        if name not in best or lat < best[name][0]:
            best[name] = (lat, str(r.get("engine")), r.get("latency_ms_min"))
    model_of = {str(r["config"]): r.get("model") for r in models}
    baselines = [n for n in best
                 if model_of.get(n) in (DEEPVO, CLASSICAL) or n in (DEEPVO, CLASSICAL)]
    ours = [n for n in best if n not in baselines]
    lines = []
    for b in baselines:
        for o in ours:
            line = (f"{b} ({best[b][1]}) / {o} ({best[o][1]}) batch-1 latency: "
                    f"{best[b][0] / best[o][0]:.1f}x")
            if best[b][2] and best[o][2]:
                line += f" (of the fastest runs: {best[b][2] / best[o][2]:.1f}x)"
            lines.append(line)
    return [""] + lines if lines else []
