"""What RAM-VO costs, next to its baselines, measured on this machine.

For each config (a preset name, e.g. ``ppo-256`` or ``deepvo``, or ``classical``) and
engine (``torch``: PyTorch eager under inference mode; ``onnx``: onnxruntime on the
exported graph) :func:`run_bench` returns one row (a dict) with

===================== =========================================================
``params``            the paper's parameter count (glimpse + core + regressor)
``params_total``      every parameter (locator and baseliner included)
``macs_per_pair``     multiply-accumulates of one deterministic forward
``gflop_per_pair``    ``2 * macs_per_pair / 1e9``
``data_fraction``     fraction of the input pixels read (1.0 for full-image models)
``whole_image``       whether the model reads every pixel (DeepVO, classical VO):
                      the baselines of the latency ratios
``latency_ms``        batch 1, median over >= 20 runs after warm-up (with
                      ``latency_ms_min``, ``latency_ms_max``, ``latency_runs``)
``throughput_pairs_s`` pairs/s at batch ``throughput_batch`` (64; smaller for
                      whole-image models)
``train_samples_s``   samples/s of one full hybrid training step at batch
                      ``train_batch`` (32; smaller for whole-image models): forward,
                      both losses, backward, both optimizer steps, PPO refinement,
                      in the arithmetic ``train_precision`` (``precision=auto``
                      resolved for this CPU)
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
                      on KITTI frames (``--data`` or ``$RAMVO_KITTI``; generated
                      ones without), decoding and preprocessing included
``cpu``               (timed rows) the CPU model, with ``cpu_extensions`` (AVX2,
                      AVX-512, AVX512-BF16, AMX): ppo-256 took 7.8 ms on a Xeon
                      with AMX and 16.2 ms on an AVX2-only EPYC
===================== =========================================================

Every timed row is measured in its own Python process (``isolate``), so its
peak memory is its own and one config cannot leave caches or allocator state
to the next. Timings are medians of repeated runs, but on a shared machine
compare rows of one run only, as ratios.

The modules: :mod:`~ramvo.bench.options` (what to measure), :mod:`~ramvo.bench.timing`
(the harness and the reference rates), :mod:`~ramvo.bench.counts` (costs without a
model), :mod:`~ramvo.bench.data` (frames), :mod:`~ramvo.bench.rows` (one measured row),
:mod:`~ramvo.bench.run` (the driver), :mod:`~ramvo.bench.table` (the text table).
"""

from .counts import CLASSICAL, WHOLE_IMAGE_BATCHES, counts, resolve_config
from .data import frame_files, kitti_frames, synthetic_frames
from .options import KITTI_ENV, NO_KITTI, BenchOptions
from .rows import TrainStep, bench_classical, bench_preprocess, bench_row, bench_synth
from .run import run_bench
from .table import format_table
from .timing import Timing, matmul_gflops, matvec_gb_s, time_calls

__all__ = [
    "BenchOptions",
    "KITTI_ENV",
    "NO_KITTI",
    "Timing",
    "time_calls",
    "matmul_gflops",
    "matvec_gb_s",
    "CLASSICAL",
    "WHOLE_IMAGE_BATCHES",
    "resolve_config",
    "counts",
    "kitti_frames",
    "synthetic_frames",
    "frame_files",
    "TrainStep",
    "bench_row",
    "bench_classical",
    "bench_preprocess",
    "bench_synth",
    "run_bench",
    "format_table",
]
