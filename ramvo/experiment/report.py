"""The results of an experiment: rows (entry x seed x set), the summary over seeds, the CSV
and ``results.md`` with the paper's tables."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..configs import RamvoConfig
from ..fileio import atomic_open
from ..metrics import GAUSSIAN_COVERAGE
from ..model.cost import data_fraction, param_counts
from ..tables import format_params, format_percent, markdown_table, plural
from .evaluation import ALL_KEYS, METRICS, UNCERTAINTY_KEYS
from .presets import ExperimentPreset, config_override, split_geometry

SETS = ("train", "test")
"""The sequence sets of a split that the tables report."""


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _cost(key: str, cfg: RamvoConfig | None) -> tuple[int | None, float | None]:
    """(parameter count, fraction of the input pixels read) of an entry."""
    if cfg is None:
        return (None, 1.0) if key == "classical" else (0, 0.0)
    # the epipolar engine's tracker reads every pixel of the frames
    return int(param_counts(cfg)["params"]), 1.0 if split_geometry(key)[1] else float(data_fraction(cfg))


CSV_FIELDS = ("preset", "config", "label", "kind", "seed", "set", "sequences", "n_sequences", *ALL_KEYS,
              "n_t_rel", "params", "data_fraction", "gt_scale", "epochs", "config_hash", "run")


def result_rows(preset: ExperimentPreset, per_sequence: list[dict[str, Any]],
                configs: Mapping[str, RamvoConfig], runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per entry x seed x set: each metric averaged over the set's sequences."""
    run_of = {(r["config"], r["seed"]): r for r in runs}
    groups: dict[tuple[str, int | None, str], list[dict[str, Any]]] = {}
    for r in per_sequence:
        groups.setdefault((r["config"], r["seed"], r["set"]), []).append(r)
    rows = []
    for (key, seed, s), items in groups.items():
        cfg = configs.get(key)
        params, fraction = _cost(key, cfg)
        run = run_of.get((split_geometry(key)[0], seed), {})  # an epipolar row: its config's run
        row: dict[str, Any] = {
            "preset": preset.name,
            "config": key,
            "label": preset.label(key),
            "kind": cfg.model if cfg is not None else "baseline",
            "seed": seed,
            "set": s,
            "sequences": " ".join(r["sequence"] for r in items),
            "n_sequences": len(items),
        }
        for m in ALL_KEYS:
            row[m] = _mean([r.get(m) for r in items])
        row["n_t_rel"] = sum(r["t_rel"] is not None for r in items)
        row.update(params=params, data_fraction=fraction, gt_scale=key == "classical",
                   epochs=cfg.epochs if cfg is not None else None,
                   config_hash=run.get("config_hash"), run=run.get("run"))
        rows.append(row)
    return rows


def _std(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def summarise(preset: ExperimentPreset, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per entry: ``<set>_<metric>`` mean and ``<set>_<metric>_std`` over seeds."""
    out = []
    for key in preset.entries:
        mine = [r for r in rows if r["config"] == key]
        if not mine:
            continue
        entry: dict[str, Any] = {
            "config": key, "label": preset.label(key), "kind": mine[0]["kind"],
            "params": mine[0]["params"], "data_fraction": mine[0]["data_fraction"],
            "gt_scale": mine[0]["gt_scale"], "n_seeds": len({r["seed"] for r in mine}),
        }
        for s in SETS:
            for m in ALL_KEYS:
                vals = [r[m] for r in mine if r["set"] == s and r[m] is not None]
                entry[f"{s}_{m}"] = float(np.mean(vals)) if vals else None
                entry[f"{s}_{m}_std"] = _std(vals)
        out.append(entry)
    return out


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """``results.csv``: the rows, one column per :data:`CSV_FIELDS` (empty where None)."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(CSV_FIELDS), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row[k] for k in CSV_FIELDS})


# ---------------------------------------------------------------- markdown

#: Config fields that the rows of the tables are named after.
ROW_DEFINING = ("model", "hidden", "glimpses", "patch", "scales", "policy", "first_location", "rl")

_DIGITS = {"t_rel": 3, "r_rel": 3, "ate": 3, "rpe_trans": 4, "rpe_rot": 4, "sigma1": 1, "sigma2": 1}


def _cell(entry: Mapping[str, Any], column: str, metric: str, bold: bool) -> str:
    mean = entry.get(column)
    if mean is None:
        return "n/a"
    d = _DIGITS[metric]
    text = f"**{mean:.{d}f}**" if bold else f"{mean:.{d}f}"
    std = entry.get(f"{column}_std")
    return f"{text} ± {std:.{d}f}" if std is not None else text


def _best(entries: Sequence[Mapping[str, Any]], column: str) -> float | None:
    """The lowest mean of a column among entries not scaled from the ground truth (None if all tie)."""
    vals = [e[column] for e in entries if e.get(column) is not None and not e.get("gt_scale")]
    return min(vals) if len(vals) > 1 and min(vals) < max(vals) else None


def _metric_rows(entries: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]],
                 lead: Callable[[Mapping[str, Any]], list[str]]) -> list[list[str]]:
    best = {c: _best(entries, c) for c, _ in columns}
    return [lead(e) + [_cell(e, c, m, best[c] is not None and e.get(c) == best[c]) for c, m in columns]
            for e in entries]


def set_names(split: Mapping[str, Any]) -> dict[str, str]:
    """Column names of the two sets: the evaluated sequences are called validation, not test,
    when they also validated the runs (chose a checkpoint or a recipe), as in the shared-subset
    and synthetic splits."""
    selected = bool(split.get("test")) and set(split["test"]) <= set(split.get("val") or [])
    return {"train": "Train", "test": "Validation" if selected else "Test"}


def format_markdown(info: Mapping[str, Any], summary: Sequence[Mapping[str, Any]],
                    per_sequence: Sequence[Mapping[str, Any]], preset: ExperimentPreset) -> str:
    """``results.md``: the main table (train/test t_rel, r_rel, ATE), RPE, per test sequence, notes."""
    split = info["split"]
    names = set_names(split)
    seeds = info["seeds"]
    epochs = info["epochs"]
    lines = [f"# {info['preset']}: {info['title']}", ""]
    lines.append(
        f"Data `{info['data']}`, split `{split['name']}` (train {' '.join(split['train'])}; "
        f"{names['test'].lower()} {' '.join(split['test'])}"
        + (", the drive that validated the runs: not a test" if names["test"] == "Validation" else "")
        + f"); {plural(len(seeds), 'seed')} ({', '.join(map(str, seeds))}); "
        + (plural(epochs, "epoch") if epochs is not None else "each config's epochs")
        + (f"; overrides: {', '.join(info['overrides'])}" if info["overrides"] else "")
        + (f"; only {', '.join(info['configs'])} of the preset" if info.get("partial") else "") + "."
    )
    lines.append("")
    if info.get("command"):
        lines += [f"Made by `{info['command']}`; these figures are its `results.json` (and `results.csv`) beside "
                  "this file.", ""]

    def lead(e: Mapping[str, Any]) -> list[str]:
        return [str(e["label"]), format_params(e["params"]), format_percent(e["data_fraction"], ".2f")]

    main = [(f"{s}_{m}", m) for s in SETS for m in ("t_rel", "r_rel", "ate")]
    header = ["Configuration", "Param.", "Data %"] + [
        f"{names[s]} {h} [{u}]" for s in SETS for k, h, u in METRICS if k in ("t_rel", "r_rel", "ate")]
    lines += markdown_table(header, _metric_rows(summary, main, lead))
    lines += ["", "Relative pose error between consecutive frames (RMSE):", ""]
    rpe = [(f"{s}_{m}", m) for s in SETS for m in ("rpe_trans", "rpe_rot")]
    header = ["Configuration"] + [f"{names[s]} {h} [{u}]" for s in SETS for k, h, u in METRICS
                                  if k in ("rpe_trans", "rpe_rot")]
    lines += markdown_table(header, _metric_rows(summary, rpe, lambda e: [str(e["label"])]))

    calibrated = [e for e in summary if any(e.get(f"{s}_{m}") is not None for s in SETS for m in UNCERTAINTY_KEYS)]
    if calibrated:
        lines += ["", "Predicted uncertainty: percent of the frame-to-frame pose components (3 angles, "
                  "3 translations) whose error is within 1 and 2 predicted standard deviations "
                  f"(a calibrated Gaussian: {GAUSSIAN_COVERAGE[1]:.1f} % and {GAUSSIAN_COVERAGE[2]:.1f} %; "
                  "less is over-confident):", ""]
        cov = [(f"{s}_{m}", m) for s in SETS for m in UNCERTAINTY_KEYS]
        header = ["Configuration"] + [f"{names[s]} within {m[-1]}σ [%]" for s in SETS for m in UNCERTAINTY_KEYS]
        lines += markdown_table(header, [[str(e["label"])] + [_cell(e, c, m, False) for c, m in cov] for e in calibrated])

    if len(split["test"]) > 1:
        test_lines = _per_test_sequence(summary, per_sequence, split["test"])
        lines += ["", f"Per {names['test'].lower()} sequence (mean over seeds):", "", *test_lines]

    lines += ["", "Notes:", ""]
    lines.append(
        "- " + ("mean ± std over seeds" if len(seeds) > 1 else "one seed, so no std")
        + "; each value is the mean over the sequences of the set (for t_rel and r_rel, over those of "
        "100 m or more); t_rel [%] and r_rel [deg/100 m] are the KITTI devkit's errors over segments of "
        "100-800 m; ATE is the RMSE after SE(3) alignment; lowest values in bold (classical VO with "
        "ground-truth scale excluded)."
    )
    training = info.get("training") or {}
    if any(t["cpu_minutes"] > 0 for t in training.values()):
        lines.append("- training per run (mean over seeds; CPU time of every thread, training epochs only): "
                     + "; ".join(f"{label} {t['cpu_minutes']:.1f} CPU-min, {t['epochs']:.0f} epochs"
                                 + (f" (after {t['init_cpu_minutes']:.1f} CPU-min of the pretraining it starts from)"
                                    if t.get("init_cpu_minutes") else "")
                                 for label, t in training.items()) + ".")
    for key, path in (info.get("init_from") or {}).items():
        if key in preset.configs:
            lines.append(f"- {preset.label(key)}: every seed fine-tunes the weights of `{path}` (`--init-from`).")
    own = [o for o in info["overrides"] if config_override(o)[0] is not None]
    if own:
        lines.append(f"- overrides of one configuration each: {', '.join(own)}.")
    defining = [o for o in info["overrides"] if o.partition("=")[0].strip() in ROW_DEFINING]
    if defining:
        lines.append(f"- the overrides {', '.join(defining)} apply to every configuration: rows keep their "
                     "presets' names, parameter counts and data fractions are those of the overridden configs.")
    undefined = sorted({r["sequence"] for r in per_sequence if r["t_rel"] is None})
    if undefined:
        lines.append(
            f"- n/a: t_rel and r_rel are undefined for sequences shorter than 100 m ({' '.join(undefined)}): "
            "there is no KITTI segment to measure; compare ATE and RPE instead."
        )
    if "classical" in preset.baselines:
        lines.append(
            "- classical VO (OpenCV KLT + essential matrix) takes the length of every step from the ground "
            "truth, because a single camera cannot observe scale: its translation errors are an optimistic "
            "bound, not comparable as-is with the learned models, which estimate scale."
        )
    if "constant" in preset.baselines:
        lines.append(f"- constant motion: {info['constant_step_m']:.3f} m per frame straight ahead (the mean "
                     "training step), no rotation; zero motion: the identity at every frame.")
    return "\n".join(lines) + "\n"


def _per_test_sequence(summary: Sequence[Mapping[str, Any]], per_sequence: Sequence[Mapping[str, Any]],
                       test: Sequence[str]) -> list[str]:
    """Table V's layout: t_rel and r_rel per test sequence (RPE where t_rel is undefined everywhere)."""
    by_key: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in per_sequence:
        if r["set"] == "test":
            by_key.setdefault((r["config"], r["sequence"]), []).append(r)
    columns: list[tuple[str, str, str, str]] = []  # (column, sequence, metric, header)
    for seq in test:
        defined = any(r["t_rel"] is not None for (k, s), rs in by_key.items() if s == seq for r in rs)
        pair = (("t_rel", "t_rel [%]"), ("r_rel", "r_rel [deg/100 m]")) if defined else \
            (("rpe_trans", "RPE [m]"), ("rpe_rot", "RPE [deg]"))
        columns += [(f"{seq}_{m}", seq, m, f"Seq. {seq} {h}") for m, h in pair]
    entries = []
    for e in summary:
        row: dict[str, Any] = {"label": e["label"], "data_fraction": e["data_fraction"], "gt_scale": e["gt_scale"]}
        for column, seq, metric, _ in columns:
            row[column] = _mean([r[metric] for r in by_key.get((e["config"], seq), [])])
        entries.append(row)
    header = ["Method", "Data %"] + [h for *_, h in columns]
    best = {c: _best(entries, c) for c, *_ in columns}
    rows = [[str(e["label"]), format_percent(e["data_fraction"], ".2f")]
            + [_cell(e, c, m, best[c] is not None and e.get(c) == best[c]) for c, _, m, _ in columns]
            for e in entries]
    return markdown_table(header, rows)


__all__ = ["SETS", "CSV_FIELDS", "ROW_DEFINING", "result_rows", "summarise", "write_csv", "format_markdown"]
