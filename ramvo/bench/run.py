"""The driver of ``ramvo bench``: every config with every engine, each timed row measured in
a fresh Python process of its own (its own peak memory, no caches left by the last row)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from typing import Any, Callable, Iterable, Sequence

from ..device import cpu_info
from ..errors import BenchError, RamvoError, first_line
from .counts import CLASSICAL, counts, resolve_config
from .options import BenchOptions
from .pipeline import bench_pipeline
from .rows import (
    bench_classical,
    bench_preprocess,
    bench_row,
    bench_synth,
    check_engine,
)

NETWORK = "network"
"""The kind of a row measured by :func:`ramvo.bench.rows.bench_row`."""


def _measure(kind: str, name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    """One row measured in this process; an error becomes the row's ``error``."""
    try:
        if kind == CLASSICAL:
            return bench_classical(options)
        return bench_row(name, engine, options)
    except (RamvoError, RuntimeError, MemoryError) as exc:
        return {"config": name, "engine": engine, "error": first_line(exc)}


def _isolated(kind: str, name: str, engine: str, options: BenchOptions) -> dict[str, Any]:
    """:func:`_measure` in a fresh interpreter (:func:`worker`); its row comes back as JSON."""
    threads = str(options.thread_count())
    env = dict(os.environ, OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
    request = json.dumps({"kind": kind, "name": name, "engine": engine,
                          "options": dataclasses.asdict(options)})
    proc = subprocess.run([sys.executable, "-c", f"from {__name__} import worker; worker()"],
                          input=request, capture_output=True, text=True, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode == 0 and lines:
        return json.loads(lines[-1])
    reason = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    if proc.returncode < 0:
        reason = f"killed by signal {-proc.returncode} (out of memory?)"
    return {"config": name, "engine": engine, "error": reason}


def worker() -> None:
    """Entry point of an isolated measurement: a JSON request on stdin, a JSON row on stdout."""
    request = json.loads(sys.stdin.read())
    opts = dict(request["options"])
    for key in ("engines", "overrides"):
        opts[key] = tuple(opts[key])
    row = _measure(request["kind"], request["name"], request["engine"], BenchOptions(**opts))
    sys.stdout.write(json.dumps(row) + "\n")


def run_bench(names: Iterable[str], options: BenchOptions = BenchOptions(),
              preprocess: bool = False, synth: bool = False, pipeline: str | None = None,
              progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Measure every config with every engine; returns the rows (see :mod:`ramvo.bench`).

    Every name is resolved before anything is measured, so an unknown config fails at once.
    Timed rows carry the CPU they ran on (``cpu``, ``cpu_extensions``).
    """
    names = list(dict.fromkeys(names))
    if not names and not (preprocess or synth or pipeline):
        raise BenchError("nothing to measure: give at least one --config (or --preprocess, --synth, --pipeline)")
    for engine in options.engines:
        check_engine(engine)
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
            kind = CLASSICAL if cfg is None else NETWORK
            measure = _isolated if options.isolate else _measure
            row = measure(kind, name, engine, options)
            if "error" in row:
                row = {**counts(name, cfg), **row}
            rows.append(row)
    if preprocess:
        note("measuring preprocessing")
        rows += bench_preprocess(options)
    if synth:
        note("measuring synthesis")
        rows.append(bench_synth())
    if pipeline and options.timing:
        note(f"measuring ramvo predict end to end ({pipeline})")
        rows += bench_pipeline(options, pipeline)
    if options.timing:
        cpu = cpu_info()
        rows = [{**row, "cpu": cpu.model, "cpu_extensions": list(cpu.extensions)} for row in rows]
    return rows


__all__ = ["run_bench", "worker"]
