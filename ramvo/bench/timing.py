"""The timing harness and this machine's reference rates: matmul GFLOP/s, matvec GB/s, peak memory."""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import torch
import torch.nn.functional as F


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


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, in MB."""
    import resource  # Unix only

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 1024.0**2


__all__ = ["Timing", "time_calls", "matmul_gflops", "matvec_gb_s", "peak_rss_mb"]
