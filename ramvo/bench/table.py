"""The rows of ``ramvo bench`` as a readable text table, with the latency ratios."""

from __future__ import annotations

from typing import Any, Sequence

from ..tables import MISSING, format_number, format_params, format_percent, text_table

DATA_ROWS = ("preprocess", "synth")
PIPELINE_ROWS = ("predict",)
"""Configs of the end-to-end rows (``--pipeline``), listed last."""
"""Configs of the data pipeline's rows, listed under the table of the models."""
HEADER = ("config", "engine", "params", "GFLOP", "data%", "lat ms", "min-max ms", "floor ms", "floor%",
          "MB/pair", "mem floor ms", "pairs/s", "train/s", "stream f/s", "RSS MB", "mm GF/s", "mv GB/s")
LEFT = 2
"""Columns aligned left (the names); they stay even when empty."""


def _at_batch(value: float | None, batch: int | None) -> str:
    """``120.0 @64``: a rate and the batch it was measured at."""
    text = format_number(value, ".1f")
    return text if batch is None else f"{text} @{batch}"


def _cells(r: dict[str, Any]) -> list[str]:
    lat_range = (f"{format_number(r.get('latency_ms_min'), '.1f')}-{format_number(r.get('latency_ms_max'), '.1f')}"
                 if r.get("latency_ms_min") is not None else MISSING)
    return [
        str(r.get("config")), str(r.get("engine", MISSING)), format_params(r.get("params")),
        format_number(r.get("gflop_per_pair"), ".3f"), format_percent(r.get("data_fraction"), ".1f"),
        format_number(r.get("latency_ms"), ".2f"), lat_range, format_number(r.get("floor_ms"), ".2f"),
        format_percent(r.get("fraction_of_floor"), ".0f"),
        format_number(r.get("weight_mb_per_pair"), ".1f"), format_number(r.get("memory_floor_ms"), ".2f"),
        _at_batch(r.get("throughput_pairs_s"), r.get("throughput_batch")),
        _at_batch(r.get("train_samples_s"), r.get("train_batch")),
        format_number(r.get("stream_frames_s"), ".1f"), format_number(r.get("peak_rss_mb"), ".0f"),
        format_number(r.get("matmul_gflops"), ".0f"), format_number(r.get("matvec_gb_s"), ".1f"),
    ]


def _models_table(models: Sequence[dict[str, Any]]) -> str:
    """The table of the model rows, without the columns that no row fills."""
    cells = [_cells(r) for r in models]
    keep = [i for i in range(len(HEADER)) if i < LEFT or any(row[i] != MISSING for row in cells)]
    return text_table([HEADER[i] for i in keep], [[row[i] for i in keep] for row in cells], left=LEFT)


def _notes(models: Sequence[dict[str, Any]]) -> list[str]:
    notes = [f"{r['config']} ({r.get('engine')}): {r['error']}" for r in models if r.get("error")]
    notes += [f"{r['config']} ({r.get('engine')}): frames {r['frames']}" for r in models if r.get("frames")]
    notes += [f"{r['config']} ({r.get('engine')}): max |onnx - torch| = {r['max_abs_diff']:.1e}"
              for r in models if r.get("max_abs_diff") is not None]
    return notes


def _data_lines(data: Sequence[dict[str, Any]]) -> list[str]:
    lines = ["data pipeline (frames/s):"]
    for r in data:
        if r.get("error"):
            lines.append(f"  {r['config']}: {r['error']}")
        else:
            src = f", {r['source']}" if r.get("source") else ""
            lines.append(f"  {r['config']:<10} {r['workers']} worker(s)  "
                         f"{format_number(r.get('frames_s'), '8.1f')}  ({r['frames']} frames{src})")
    return lines


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as a readable text table, the latency ratios, notes, then the data rows."""
    models = [r for r in rows if r.get("config") not in DATA_ROWS + PIPELINE_ROWS]
    pipeline = [r for r in rows if r.get("config") in PIPELINE_ROWS]
    data = [r for r in rows if r.get("config") in DATA_ROWS]
    lines: list[str] = []
    if models:
        lines.append(_models_table(models))
        ratios = _ratios(models)
        if ratios:
            lines += ["", *ratios]
        notes = _notes(models)
        if notes:
            lines += ["", *notes]
    if data:
        lines += ["", *_data_lines(data)]
    if pipeline:
        lines += ["", *_pipeline_lines(pipeline)]
    return "\n".join(lines)


def _pipeline_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = ["ramvo predict end to end (frames/s) against the model alone (pairs/s, every thread):"]
    for r in rows:
        cpu = ", ".join(f"{k} {v:.1f}" for k, v in r["cpu_ms"].items())
        lines.append(f"  {r['engine']:<5} {r['geometry']:<15} {r['frames_s']:6.1f} f/s  model alone "
                     f"{r['model_pairs_s']:6.1f} pairs/s  ({100 * r['fraction']:.0f} %)  CPU ms a frame: {cpu}; "
                     f"bound {format_number(r.get('cpu_bound_frames_s'), '.0f')} f/s on {r['threads']} cores "
                     f"({r['frames']} frames, {r['source']})")
    return lines


def _ratios(models: Sequence[dict[str, Any]]) -> list[str]:
    """Best batch-1 latency of every whole-image baseline against every RAM-VO config's best."""
    best: dict[str, tuple[float, str, float | None]] = {}
    for r in models:
        lat = r.get("latency_ms")
        if lat is None:
            continue
        name = str(r["config"])
        if name not in best or lat < best[name][0]:
            best[name] = (lat, str(r.get("engine")), r.get("latency_ms_min"))
    whole = {str(r["config"]) for r in models if r.get("whole_image")}
    baselines = [n for n in best if n in whole]
    ours = [n for n in best if n not in whole]
    lines = []
    for b in baselines:
        for o in ours:
            line = (f"{b} ({best[b][1]}) / {o} ({best[o][1]}) batch-1 latency: "
                    f"{best[b][0] / best[o][0]:.1f}x")
            if best[b][2] and best[o][2]:
                line += f" (of the fastest runs: {best[b][2] / best[o][2]:.1f}x)"
            lines.append(line)
    return lines


__all__ = ["format_table"]
