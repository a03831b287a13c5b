"""The paper's tables as experiments: configs x seeds, trained, predicted, evaluated, tabulated.

An experiment preset (:data:`EXPERIMENTS`) names the configurations of one table
of the paper and the baselines that need no training. :func:`run_experiment`
trains each configuration once per seed, predicts the train and test sequences
of the split with the final checkpoint, evaluates them against the ground truth,
and writes the table::

    DIR/runs/<config>-<config_hash>/   one training per config x seed (seed and epochs
                                       are config fields, so every run has its own hash)
        checkpoints/ history.jsonl tb/ the trainer's run folder
        pred/XX.txt                    trajectory of sequence XX from the final checkpoint
        evaluation.json                metrics per sequence, reused while last.pt is unchanged
    DIR/baselines/<name>/pred/XX.txt, evaluation.json
    DIR/results.csv                    one row per configuration x seed x sequence set
    DIR/results.json                   the rows, the summary, the per-sequence metrics
    DIR/results.md                     the table: mean +- std over seeds, as in the paper

Every step can be interrupted and continued: a finished training (its last
checkpoint has all the epochs) is not repeated, an unfinished one is resumed,
and a sequence already evaluated with the current final checkpoint is not
predicted again.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .configs import RamvoConfig, get_config, parse_override
from .errors import CheckpointError, ExperimentError
from .fileio import atomic_open, check_output_dir, read_json, write_json

log = logging.getLogger(__name__)

__all__ = [
    "BASELINES",
    "EXPERIMENTS",
    "LABELS",
    "METRICS",
    "ExperimentPreset",
    "ExperimentOptions",
    "ExperimentResult",
    "default_split",
    "get_experiment",
    "run_experiment",
    "format_markdown",
]

#: Baselines evaluated without training.
BASELINES = ("classical", "constant", "zero")

#: Metrics of a sequence set, in table order: (key, header, unit).
METRICS: tuple[tuple[str, str, str], ...] = (
    ("t_rel", "t_rel", "%"),
    ("r_rel", "r_rel", "deg/100 m"),
    ("ate", "ATE", "m"),
    ("rpe_trans", "RPE", "m"),
    ("rpe_rot", "RPE", "deg"),
)
METRIC_KEYS = tuple(k for k, _, _ in METRICS)
#: Calibration of a predicted uncertainty (ESP-VO): percent of the frame-to-frame pose
#: components whose error is within 1 and 2 predicted standard deviations (None for other models).
UNCERTAINTY_KEYS = ("sigma1", "sigma2")
ALL_KEYS = (*METRIC_KEYS, *UNCERTAINTY_KEYS)
SETS = ("train", "test")

#: Row names of the paper's tables (Tables II, III and V).
LABELS: dict[str, str] = {
    "center-1": "1 glimpse at center",
    "random-1": "1 glimpse random",
    "glimpses-4": "4 glimpses",
    "glimpses-8": "8 glimpses",
    "random-8": "8 glimpses random",
    "glimpses-12": "12 glimpses",
    "ppo-256": "PPO 256",
    "ppo-512": "PPO 512",
    "ppo-1024": "PPO 1024",
    "deepvo": "DeepVO",
    "deepvo-small": "DeepVO (small)",
    "espvo-small": "ESP-VO (small)",
    "classical": "classical VO (GT scale)",
    "constant": "constant motion",
    "zero": "zero motion",
}


@dataclass(frozen=True)
class ExperimentPreset:
    """One table: configurations trained per seed, then baselines without training."""

    name: str
    title: str
    configs: tuple[str, ...]
    baselines: tuple[str, ...] = ()
    labels: Mapping[str, str] = field(default_factory=dict)
    """Row names that differ from :data:`LABELS` in this table."""

    def label(self, key: str) -> str:
        return self.labels.get(key, LABELS.get(key, key))

    @property
    def entries(self) -> tuple[str, ...]:
        """Configurations then baselines: the rows of the table, in order."""
        return (*self.configs, *self.baselines)


EXPERIMENTS: dict[str, ExperimentPreset] = {
    p.name: p
    for p in (
        ExperimentPreset(
            "table2", "The number of observations (paper Table II)",
            ("center-1", "random-1", "glimpses-4", "glimpses-8", "random-8", "glimpses-12"),
        ),
        ExperimentPreset(
            "table3", "PPO and the internal state capacity (paper Table III)",
            ("ppo-256", "ppo-512", "ppo-1024"),
        ),
        ExperimentPreset(
            "reinforce-vs-ppo", "REINFORCE against PPO, 8 glimpses and 1024 hidden units",
            ("glimpses-8", "ppo-1024"),
            labels={"glimpses-8": "REINFORCE 1024"},
        ),
        ExperimentPreset(
            "uncertainty", "DeepVO against ESP-VO's uncertainty head (both small, for CPU budgets)",
            ("deepvo-small", "espvo-small"),
        ),
        ExperimentPreset(
            "baselines", "RAM-VO against its baselines (cf. paper Table V)",
            ("ppo-256", "deepvo-small"), BASELINES,
            labels={"ppo-256": "RAM-VO (PPO 256)"},
        ),
    )
}


def get_experiment(name: str) -> ExperimentPreset:
    if name not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment preset {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def default_split(root: str | Path) -> str:
    """``paper`` for a full KITTI folder, ``shared-subset`` for the project's excerpt, else ``synthetic``."""
    from .data.kitti import list_sequences
    from .data.splits import SPLITS

    available = set(list_sequences(root))
    for name in ("paper", "shared-subset"):
        preset = SPLITS[name]
        if preset is not None and set(preset.sequences) <= available:
            return name
    return "synthetic"


@dataclass
class ExperimentOptions:
    """How to run an experiment preset."""

    preset: str
    data: Path
    out: Path
    seeds: int = 1
    """Seeds 0 .. seeds-1 for every configuration."""
    split: str | None = None
    """None: :func:`default_split` of ``data``."""
    epochs: int | None = None
    """None: each config's own number of epochs."""
    overrides: tuple[str, ...] = ()
    """``key=value`` config overrides applied to every configuration."""
    configs: tuple[str, ...] = ()
    """Only these configurations of the preset (default: all), e.g. to run a table in parts."""
    device: str = "auto"
    cache_dir: Path | None = None
    progress: bool = True
    max_batches_per_epoch: int | None = None  # smoke tests


@dataclass
class ExperimentResult:
    out: Path
    preset: ExperimentPreset
    split: Any
    """The :class:`ramvo.data.splits.Split` used."""
    rows: list[dict[str, Any]]
    """One per entry x seed x sequence set (the lines of ``results.csv``)."""
    summary: list[dict[str, Any]]
    """One per entry: mean and std over seeds of each metric of each set."""
    markdown: str
    runs: list[dict[str, Any]]
    """One per config x seed: its folder and what this call did ("trained", "resumed", "reused")."""
    seconds: float
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def trained(self) -> int:
        return sum(r["status"] != "reused" for r in self.runs)


# ---------------------------------------------------------------- caching


def _stamp(path: Path) -> list[int] | None:
    """(size, mtime in ns) of a file, None if it is missing: changes whenever the file is rewritten."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return [int(st.st_size), int(st.st_mtime_ns)]


def _clean(value: Any) -> Any:
    """Floats that JSON can hold (NaN and infinities become None)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _sequence_metrics(gt: np.ndarray, pred: np.ndarray) -> dict[str, Any]:
    from .metrics import evaluate

    d = evaluate(gt, pred, align="se3").to_dict()
    out = {k: _clean(d[k]) for k in (*METRIC_KEYS, "n_poses", "gt_length_m", "n_segments")}
    if d.get("note"):
        out["note"] = d["note"]
    return out


class _Evaluator:
    """Predicts sequences into ``folder/pred`` and caches their metrics in ``folder/evaluation.json``.

    The cache of a sequence is valid while ``key`` (what produced the prediction:
    a checkpoint stamp, a baseline's parameters) is unchanged and its trajectory
    file still exists.
    """

    def __init__(self, folder: Path, key: dict[str, Any], ground_truth: Mapping[str, np.ndarray]) -> None:
        self.folder = folder
        self.key = json.loads(json.dumps(key))  # as it reads back from the cache
        self.gt = ground_truth
        self.path = folder / "evaluation.json"
        (folder / "pred").mkdir(parents=True, exist_ok=True)
        cached = read_json(self.path) or {}
        self.data: dict[str, Any] = dict(cached) if cached.get("key") == self.key else {"key": self.key}
        self.data.setdefault("sequences", {})

    def evaluate(self, names: Sequence[str],
                 predict: Callable[[str], np.ndarray | tuple[np.ndarray, dict[str, Any]]]
                 ) -> dict[str, dict[str, Any]]:
        """Metrics of each sequence; ``predict(name)`` returns its poses, or the poses and
        extra metrics of the sequence (a dict merged into its results)."""
        from .trajectory import write_kitti

        results: dict[str, dict[str, Any]] = {}
        for name in names:
            cached = self.data["sequences"].get(name)
            pred_file = self.folder / "pred" / f"{name}.txt"
            if cached is not None and pred_file.exists():
                results[name] = cached
                continue
            predicted = predict(name)
            poses, extra = predicted if isinstance(predicted, tuple) else (predicted, {})
            write_kitti(pred_file, poses)
            results[name] = {**_sequence_metrics(self.gt[name], poses), **extra}
            self.data["sequences"][name] = results[name]
            self.save()
        return results

    def save(self, **extra: Any) -> None:
        self.data.update(extra)
        write_json(self.path, self.data)


# ---------------------------------------------------------------- the experiment


@dataclass
class _Run:
    key: str
    seed: int
    config: RamvoConfig
    folder: Path


def _check_overrides(overrides: Sequence[str]) -> None:
    for text in overrides:
        key, _ = parse_override(text)
        if key == "seed":
            raise ExperimentError(f"--set {text}: the seeds of an experiment come from --seeds N (seeds 0..N-1)")
        if key == "epochs":
            raise ExperimentError(f"--set {text}: give the number of epochs with --epochs")


def _plan_runs(preset: ExperimentPreset, opts: ExperimentOptions, runs_dir: Path) -> list[_Run]:
    """Every config x seed with its run folder, built (and checked) before any training."""
    runs = []
    for name in preset.configs:
        base = get_config(name, opts.overrides)
        for seed in range(opts.seeds):
            changes: dict[str, Any] = {"seed": seed}
            if opts.epochs is not None:
                changes["epochs"] = opts.epochs
            cfg = base.replace(**changes)
            runs.append(_Run(name, seed, cfg, runs_dir / f"{name}-{cfg.config_hash()}"))
    return runs


def _selected(preset: ExperimentPreset, configs: Sequence[str]) -> tuple[str, ...]:
    unknown = [c for c in configs if c not in preset.configs]
    if unknown:
        raise ExperimentError(f"config(s) {', '.join(unknown)} are not part of experiment {preset.name!r}; "
                              f"its configs are {', '.join(preset.configs)}")
    return tuple(c for c in preset.configs if c in configs) if configs else preset.configs


def _epochs_done(last: Path) -> int | None:
    """Epochs completed by the checkpoint ``last`` (None if there is none)."""
    from .checkpoint import load_checkpoint

    if not last.exists():
        return None
    try:
        return int(load_checkpoint(last)["epoch"])
    except (CheckpointError, KeyError, TypeError, ValueError) as exc:
        raise ExperimentError(
            f"cannot tell how far the run in {last.parent.parent} got ({exc}); "
            f"delete that folder to train it again"
        ) from None


def _ensure_trained(run: _Run, opts: ExperimentOptions, split_name: str) -> str:
    """Train, resume or reuse ``run``; return what was done."""
    from .train.trainer import TrainOptions, train

    last = run.folder / "checkpoints" / "last.pt"
    cache = read_json(run.folder / "evaluation.json") or {}
    if cache.get("last") == _stamp(last) and cache.get("epochs_done") == run.config.epochs and last.exists():
        return "reused"
    done = _epochs_done(last)
    if done is not None and done >= run.config.epochs:
        return "reused"
    t0 = time.monotonic()
    train(run.config, TrainOptions(
        data=opts.data, split=split_name, out=run.folder, epochs=None, resume=done is not None,
        device=opts.device, cache_dir=opts.cache_dir, progress=opts.progress,
        max_batches_per_epoch=opts.max_batches_per_epoch,
    ))
    status = "resumed" if done is not None else "trained"
    log.info("%s seed %d: %s to epoch %d in %.0f s", run.key, run.seed, status, run.config.epochs,
             time.monotonic() - t0)
    return status


def _evaluate_run(run: _Run, opts: ExperimentOptions, names: Sequence[str],
                  gt: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Metrics of every sequence of ``names`` predicted with the run's final checkpoint.

    The final weights, not the best validated ones: the paper trains a fixed
    number of epochs without early stopping, and the validation sequence of the
    shared subset and of a synthetic folder is also its test sequence, so a
    choice by validation would be a choice on the test set.
    """
    last = run.folder / "checkpoints" / "last.pt"
    if not last.exists():
        raise ExperimentError(f"run {run.folder} finished without a final checkpoint ({last}); "
                              "delete the folder to train it again")
    key: dict[str, Any] = {"config_hash": run.config.config_hash(), "checkpoint": _stamp(last)}
    if run.config.uncertainty:
        key["calibration"] = list(UNCERTAINTY_KEYS)  # results of older versions lack them
    ev = _Evaluator(run.folder, key, gt)
    odometry: list[Any] = []

    def predict(name: str) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
        from .data.cache import build_cache
        from .data.dataset import PairDataset
        from .data.targets import integrate_targets
        from .metrics import sigma_coverage
        from .predict import Odometry
        from .train.validate import predict_dataset, predict_dataset_sigma

        if not odometry:
            odometry.append(Odometry.from_checkpoint(last, device=opts.device))
        vo = odometry[0]
        seq = build_cache(opts.data, name, cache_dir=opts.cache_dir, settings=vo.settings, progress=False)
        dataset = PairDataset([seq], vo.image_stats, vo.target_stats)
        if not run.config.uncertainty:
            vectors, _ = predict_dataset(vo.model, dataset, vo.target_stats, vo.device, batch_size=16)
            return integrate_targets(vectors)
        vectors, sigma, truth = predict_dataset_sigma(vo.model, dataset, vo.target_stats, vo.device,
                                                      batch_size=16)
        extra = ({} if truth is None else
                 {"sigma1": sigma_coverage(vectors, sigma, truth, 1.0),
                  "sigma2": sigma_coverage(vectors, sigma, truth, 2.0)})
        return integrate_targets(vectors), extra

    results = ev.evaluate(names, predict)
    ev.save(last=_stamp(last), epochs_done=run.config.epochs)
    return results


def _evaluate_baseline(name: str, folder: Path, data: Path, names: Sequence[str],
                       gt: Mapping[str, np.ndarray], step: float) -> dict[str, dict[str, Any]]:
    from .baselines.constant import constant_motion, zero_motion

    if name == "classical":
        from .baselines.classical import ClassicalSettings, classical_trajectory

        settings = ClassicalSettings()
        key: dict[str, Any] = {"baseline": name, "gt_scale": True, "settings": asdict(settings)}

        def predict(seq: str) -> np.ndarray:
            return classical_trajectory(data, seq, use_gt_scale=True, settings=settings)
    elif name == "constant":
        key = {"baseline": name, "step": step}

        def predict(seq: str) -> np.ndarray:
            return constant_motion(len(gt[seq]), step)
    else:
        key = {"baseline": name}

        def predict(seq: str) -> np.ndarray:
            return zero_motion(len(gt[seq]))
    # the ground truth is part of the key: a changed dataset is evaluated again
    key["frames"] = {seq: len(gt[seq]) for seq in names}
    return _Evaluator(folder, key, gt).evaluate(names, predict)


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _cost(key: str, cfg: RamvoConfig | None) -> tuple[int | None, float | None]:
    """(parameter count, fraction of the input pixels read) of an entry."""
    if cfg is None:
        return (None, 1.0) if key == "classical" else (0, 0.0)
    from .model.cost import data_fraction, param_counts

    return int(param_counts(cfg)["params"]), float(data_fraction(cfg))


def run_experiment(opts: ExperimentOptions) -> ExperimentResult:
    """Run (or continue) the experiment described by ``opts``; see the module docstring."""
    from .baselines.constant import mean_step_length
    from .data.kitti import read_sequence
    from .data.splits import get_split
    from .geometry import invert

    t0 = time.monotonic()
    preset = get_experiment(opts.preset)
    if opts.configs:
        preset = replace(preset, configs=_selected(preset, opts.configs))
    if opts.seeds < 1:
        raise ExperimentError(f"--seeds must be at least 1 (got {opts.seeds})")
    if opts.epochs is not None and opts.epochs < 1:
        raise ExperimentError(f"--epochs must be at least 1 (got {opts.epochs})")
    opts = replace(opts, data=Path(opts.data), out=Path(opts.out),
                   cache_dir=Path(opts.cache_dir) if opts.cache_dir is not None else None)
    data = opts.data
    split = get_split(opts.split or default_split(data), data)
    if not split.test:
        raise ExperimentError(f"split {split.name!r} has no test sequence")
    _check_overrides(opts.overrides)
    runs_dir = Path(opts.out) / "runs"
    runs = _plan_runs(preset, opts, runs_dir)

    sets = {"train": list(split.train), "test": list(split.test)}
    names = list(dict.fromkeys([*sets["train"], *sets["test"]]))
    gt: dict[str, np.ndarray] = {}
    for name in names:
        poses = read_sequence(data, name).poses
        if poses is None:
            raise ExperimentError(f"sequence {name} of split {split.name!r} has no ground truth "
                                  f"({data / 'poses' / (name + '.txt')}); it cannot be evaluated")
        gt[name] = invert(poses[0])[None] @ poses
    step = mean_step_length([gt[n] for n in sets["train"]])

    out = check_output_dir(opts.out, "experiment folder")
    runs_dir.mkdir(exist_ok=True)
    log.info("experiment %s: %s (%s x %s) and %s on split %s (train %s; test %s)",
             preset.name, _plural(len(runs), "run"), _plural(len(preset.configs), "config"),
             _plural(opts.seeds, "seed"), _plural(len(preset.baselines), "baseline"), split.name,
             " ".join(sets["train"]), " ".join(sets["test"]))

    per_sequence: list[dict[str, Any]] = []
    run_log: list[dict[str, Any]] = []
    configs: dict[str, RamvoConfig] = {}
    for i, run in enumerate(runs, 1):
        log.info("[%d/%d] %s seed %d (%s)", i, len(runs), run.key, run.seed, run.folder)
        status = _ensure_trained(run, opts, split.name)
        results = _evaluate_run(run, opts, names, gt)
        configs.setdefault(run.key, run.config)
        run_log.append({"config": run.key, "seed": run.seed, "run": str(run.folder),
                        "config_hash": run.config.config_hash(), "status": status})
        per_sequence += _per_sequence(run.key, run.seed, sets, results)
    for name in preset.baselines:
        log.info("baseline %s", name)
        results = _evaluate_baseline(name, out / "baselines" / name, data, names, gt, step)
        per_sequence += _per_sequence(name, None, sets, results)

    rows = _rows(preset, per_sequence, configs, run_log)
    summary = _summary(preset, rows)
    info = {
        "preset": preset.name,
        "title": preset.title,
        "data": str(data),
        "split": {"name": split.name, "train": split.train, "val": split.val, "test": split.test},
        "seeds": list(range(opts.seeds)),
        "epochs": opts.epochs,
        "overrides": list(opts.overrides),
        "constant_step_m": step,
        "configs": list(preset.configs),
        "partial": preset.configs != get_experiment(preset.name).configs,
    }
    markdown = format_markdown(info, summary, per_sequence, preset)
    files = {"csv": out / "results.csv", "json": out / "results.json", "md": out / "results.md"}
    _write_csv(files["csv"], rows)
    seconds = time.monotonic() - t0
    write_json(files["json"], {**info, "rows": rows, "summary": summary, "per_sequence": per_sequence,
                                "runs": run_log, "seconds": seconds})
    with atomic_open(files["md"], "w", encoding="utf-8") as fh:
        fh.write(markdown)
    return ExperimentResult(out, preset, split, rows, summary, markdown, run_log, seconds, files)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _per_sequence(key: str, seed: int | None, sets: Mapping[str, list[str]],
                  results: Mapping[str, dict[str, Any]]) -> list[dict[str, Any]]:
    return [{"config": key, "seed": seed, "set": s, "sequence": name, **results[name]}
            for s in SETS for name in sets[s]]


CSV_FIELDS = ("preset", "config", "label", "kind", "seed", "set", "sequences", "n_sequences", *ALL_KEYS,
              "n_t_rel", "params", "data_fraction", "gt_scale", "epochs", "config_hash", "run")


def _rows(preset: ExperimentPreset, per_sequence: list[dict[str, Any]], configs: Mapping[str, RamvoConfig],
          runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per entry x seed x set: each metric averaged over the set's sequences."""
    run_of = {(r["config"], r["seed"]): r for r in runs}
    groups: dict[tuple[str, int | None, str], list[dict[str, Any]]] = {}
    for r in per_sequence:
        groups.setdefault((r["config"], r["seed"], r["set"]), []).append(r)
    rows = []
    for (key, seed, s), items in groups.items():
        cfg = configs.get(key)
        params, fraction = _cost(key, cfg)
        run = run_of.get((key, seed), {})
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


def _summary(preset: ExperimentPreset, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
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


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(CSV_FIELDS), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row[k] for k in CSV_FIELDS})


# ---------------------------------------------------------------- markdown

#: Config fields that the rows of the tables are named after.
ROW_DEFINING = ("model", "hidden", "glimpses", "patch", "scales", "policy", "first_location", "rl")

_DIGITS = {"t_rel": 3, "r_rel": 3, "ate": 3, "rpe_trans": 4, "rpe_rot": 4, "sigma1": 1, "sigma2": 1}


def _params(n: int | None) -> str:
    if n is None:
        return "-"
    if n >= 1_000_000:
        return f"{n / 1e6:.2f}M"
    if n >= 1_000:
        return f"{n / 1e3:.1f}k"
    return str(n)


def _fraction(f: float | None) -> str:
    return "-" if f is None else f"{100 * f:.2f}"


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


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> list[str]:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join(":---" if i < left else "---:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _metric_rows(entries: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]],
                 lead: Callable[[Mapping[str, Any]], list[str]]) -> list[list[str]]:
    best = {c: _best(entries, c) for c, _ in columns}
    return [lead(e) + [_cell(e, c, m, best[c] is not None and e.get(c) == best[c]) for c, m in columns]
            for e in entries]


def format_markdown(info: Mapping[str, Any], summary: Sequence[Mapping[str, Any]],
                    per_sequence: Sequence[Mapping[str, Any]], preset: ExperimentPreset) -> str:
    """``results.md``: the main table (train/test t_rel, r_rel, ATE), RPE, per test sequence, notes."""
    split = info["split"]
    seeds = info["seeds"]
    epochs = info["epochs"]
    lines = [f"# {info['preset']}: {info['title']}", ""]
    lines.append(
        f"Data `{info['data']}`, split `{split['name']}` (train {' '.join(split['train'])}; "
        f"test {' '.join(split['test'])}); {_plural(len(seeds), 'seed')} ({', '.join(map(str, seeds))}); "
        + (_plural(epochs, "epoch") if epochs is not None else "each config's epochs")
        + (f"; overrides: {', '.join(info['overrides'])}" if info["overrides"] else "")
        + (f"; only {', '.join(info['configs'])} of the preset" if info.get("partial") else "") + "."
    )
    lines.append("")

    def lead(e: Mapping[str, Any]) -> list[str]:
        return [str(e["label"]), _params(e["params"]), _fraction(e["data_fraction"])]

    main = [(f"{s}_{m}", m) for s in SETS for m in ("t_rel", "r_rel", "ate")]
    header = ["Configuration", "Param.", "Data %"] + [
        f"{s.capitalize()} {h} [{u}]" for s in SETS for k, h, u in METRICS if k in ("t_rel", "r_rel", "ate")]
    lines += _table(header, _metric_rows(summary, main, lead))
    lines += ["", "Relative pose error between consecutive frames (RMSE):", ""]
    rpe = [(f"{s}_{m}", m) for s in SETS for m in ("rpe_trans", "rpe_rot")]
    header = ["Configuration"] + [f"{s.capitalize()} {h} [{u}]" for s in SETS for k, h, u in METRICS
                                  if k in ("rpe_trans", "rpe_rot")]
    lines += _table(header, _metric_rows(summary, rpe, lambda e: [str(e["label"])]))

    calibrated = [e for e in summary if any(e.get(f"{s}_{m}") is not None for s in SETS for m in UNCERTAINTY_KEYS)]
    if calibrated:
        from .metrics import GAUSSIAN_COVERAGE

        lines += ["", "Predicted uncertainty: percent of the frame-to-frame pose components (3 angles, "
                  "3 translations) whose error is within 1 and 2 predicted standard deviations "
                  f"(a calibrated Gaussian: {GAUSSIAN_COVERAGE[1]:.1f} % and {GAUSSIAN_COVERAGE[2]:.1f} %; "
                  "less is over-confident):", ""]
        cov = [(f"{s}_{m}", m) for s in SETS for m in UNCERTAINTY_KEYS]
        header = ["Configuration"] + [f"{s.capitalize()} within {m[-1]}σ [%]" for s in SETS for m in UNCERTAINTY_KEYS]
        lines += _table(header, [[str(e["label"])] + [_cell(e, c, m, False) for c, m in cov] for e in calibrated])

    if len(split["test"]) > 1:
        test_lines = _per_test_sequence(summary, per_sequence, split["test"])
        lines += ["", "Per test sequence (mean over seeds):", "", *test_lines]

    lines += ["", "Notes:", ""]
    lines.append(
        "- " + ("mean ± std over seeds" if len(seeds) > 1 else "one seed, so no std")
        + "; each value is the mean over the sequences of the set (for t_rel and r_rel, over those of "
        "100 m or more); t_rel [%] and r_rel [deg/100 m] are the KITTI devkit's errors over segments of "
        "100-800 m; ATE is the RMSE after SE(3) alignment; lowest values in bold (classical VO with "
        "ground-truth scale excluded)."
    )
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
    rows = [[str(e["label"]), _fraction(e["data_fraction"])]
            + [_cell(e, c, m, best[c] is not None and e.get(c) == best[c]) for c, _, m, _ in columns]
            for e in entries]
    return _table(header, rows)
