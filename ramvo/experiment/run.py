"""Running an experiment: every config x seed trained, resumed or reused, its final checkpoint
predicted and evaluated, the baselines evaluated, the results written (see :mod:`ramvo.experiment`)."""

from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..baselines.classical import ClassicalSettings, classical_trajectory
from ..baselines.constant import constant_motion, mean_step_length, zero_motion
from ..checkpoint import load_checkpoint
from ..configs import RamvoConfig, get_config, parse_override
from ..data.cache import build_cache
from ..data.dataset import PairDataset
from ..data.kitti import list_sequences, read_sequence
from ..data.splits import SPLITS, get_split
from ..data.targets import integrate_targets
from ..epipolar import EpipolarOdometry, EpipolarSettings
from ..errors import CheckpointError, ExperimentError
from ..fileio import atomic_open, check_output_dir, read_json, write_json
from ..geometry import rebase
from ..metrics import sigma_coverage
from ..plots.compute import plot_compute
from ..plots.training import read_history
from ..predict import Odometry
from ..sources import sequence_camera
from ..tables import finite, plural
from ..train.trainer import TrainOptions, budget_spent, checkpoint_cpu_seconds, cpu_seconds, train
from ..train.validate import predict_dataset, predict_dataset_sigma
from .evaluation import UNCERTAINTY_KEYS, Evaluator, stamp
from .presets import GEOMETRY_ROWS, GROUND, ExperimentPreset, config_override, get_experiment
from .report import SETS, format_markdown, result_rows, summarise, write_csv

log = logging.getLogger(__name__)


def default_split(root: str | Path) -> str:
    """``paper`` for a full KITTI folder, ``shared-subset`` for the project's excerpt, else ``synthetic``."""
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
    """``key=value`` config overrides applied to every configuration, ``CONFIG:key=value`` to
    that configuration only (e.g. ``deepvo-small:budget_cpu_s=3000``)."""
    init_from: Mapping[str, Path] = field(default_factory=dict)
    """Configuration -> checkpoint whose weights its runs start from (fine-tuning, e.g. from a
    pretraining); each such run has a folder of its own, and the report counts the
    checkpoint's own training CPU time beside the run's."""
    configs: tuple[str, ...] = ()
    """Only these configurations of the preset (default: all), e.g. to run a table in parts."""
    device: str = "auto"
    cache_dir: Path | None = None
    progress: bool = True
    max_batches_per_epoch: int | None = None  # smoke tests
    command: str | None = None
    """The command line that ran it, written at the head of ``results.md``."""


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


@dataclass
class _Run:
    key: str
    seed: int
    config: RamvoConfig
    folder: Path
    init: Path | None = None
    """The checkpoint the run starts from (``--init-from``), or None."""
    init_cpu_seconds: float = 0.0
    """The training CPU seconds of that checkpoint's own run."""


def split_overrides(overrides: Sequence[str], configs: Sequence[str]) -> tuple[list[str], dict[str, list[str]]]:
    """(the ``key=value`` overrides of every configuration, configuration -> its own ``CONFIG:key=value``
    ones), the order of each kept; a prefix must name one of ``configs``."""
    common: list[str] = []
    own: dict[str, list[str]] = {}
    for text in overrides:
        name, change = config_override(text)
        if name is None:
            common.append(text)
        elif name in configs:
            own.setdefault(name, []).append(change)
        else:
            raise ExperimentError(f"--set {text}: {name!r} is not a config of this experiment; "
                                  f"its configs are {', '.join(configs)}")
    return common, own


def _check_overrides(overrides: Sequence[str]) -> None:
    for full in overrides:
        text = config_override(full)[1]
        key, _ = parse_override(text)
        if key == "seed":
            raise ExperimentError(f"--set {text}: the seeds of an experiment come from --seeds N (seeds 0..N-1)")
        if key == "epochs":
            raise ExperimentError(f"--set {text}: give the number of epochs with --epochs")


def _init_source(name: str, path: Path) -> tuple[str, float]:
    """(8 hex digits of the sha1 of the checkpoint ``path``, its run's training CPU seconds)."""
    if not path.is_file():
        raise ExperimentError(f"--init-from {name}={path}: no such checkpoint file")
    digest = hashlib.sha1()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    try:
        state = load_checkpoint(path)
    except CheckpointError as exc:
        raise ExperimentError(f"--init-from {name}={path}: {exc}") from None
    return digest.hexdigest()[:8], checkpoint_cpu_seconds(state)


def plan_runs(preset: ExperimentPreset, opts: ExperimentOptions, runs_dir: Path) -> list[_Run]:
    """Every config x seed with its run folder, built (and checked) before any training.

    A run started from an ``init_from`` checkpoint is named after that file's content too
    (``NAME-HASH-from-SHA``), so it never reuses a run trained from scratch or from another
    checkpoint."""
    every = get_experiment(preset.name).configs  # a run of some configs takes the options of all
    unknown = [c for c in opts.init_from if c not in every]
    if unknown:
        raise ExperimentError(f"--init-from {unknown[0]}=...: {unknown[0]!r} is not a config of experiment "
                              f"{preset.name!r}; its configs are {', '.join(every)}")
    common, own = split_overrides(opts.overrides, every)
    runs = []
    for name in preset.configs:
        base = get_config(name, (*preset.overrides, *common, *own.get(name, [])))
        init = Path(opts.init_from[name]) if name in opts.init_from else None
        digest, init_cpu = _init_source(name, init) if init is not None else ("", 0.0)
        for seed in range(opts.seeds):
            changes: dict[str, Any] = {"seed": seed}
            if opts.epochs is not None:
                changes["epochs"] = opts.epochs
            cfg = base.replace(**changes)
            folder = f"{name}-{cfg.config_hash()}" + (f"-from-{digest}" if init is not None else "")
            runs.append(_Run(name, seed, cfg, runs_dir / folder, init, init_cpu))
    return runs


def _selected(preset: ExperimentPreset, configs: Sequence[str]) -> tuple[str, ...]:
    unknown = [c for c in configs if c not in preset.configs]
    if unknown:
        raise ExperimentError(f"config(s) {', '.join(unknown)} are not part of experiment {preset.name!r}; "
                              f"its configs are {', '.join(preset.configs)}")
    return tuple(c for c in preset.configs if c in configs) if configs else preset.configs


def _finished(cfg: RamvoConfig, last: Path) -> bool | None:
    """Whether the checkpoint ``last`` finished its training (all epochs, or the CPU budget
    spent); None if there is no checkpoint."""
    if not last.exists():
        return None
    try:
        state = load_checkpoint(last)
        return int(state["epoch"]) >= cfg.epochs or budget_spent(cfg, list(state.get("history", [])))
    except (CheckpointError, KeyError, TypeError, ValueError) as exc:
        raise ExperimentError(
            f"cannot tell how far the run in {last.parent.parent} got ({exc}); "
            f"delete that folder to train it again"
        ) from None


def _ensure_trained(run: _Run, opts: ExperimentOptions, split_name: str) -> str:
    """Train, resume or reuse ``run``; return what was done."""
    last = run.folder / "checkpoints" / "last.pt"
    cache = read_json(run.folder / "evaluation.json") or {}
    if cache.get("last") == stamp(last) and cache.get("finished") and last.exists():
        return "reused"
    done = _finished(run.config, last)
    if done:
        return "reused"
    t0 = time.monotonic()
    train(run.config, TrainOptions(
        data=opts.data, split=split_name, out=run.folder, epochs=None, resume=done is not None,
        device=opts.device, cache_dir=opts.cache_dir, progress=opts.progress,
        max_batches_per_epoch=opts.max_batches_per_epoch,
        init_from=run.init if done is None else None,  # a resumed run has its own weights
    ))
    status = "resumed" if done is not None else "trained"
    log.info("%s seed %d: %s in %.0f s", run.key, run.seed, status, time.monotonic() - t0)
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
    key: dict[str, Any] = {"config_hash": run.config.config_hash(), "checkpoint": stamp(last)}
    if run.config.uncertainty:
        key["calibration"] = list(UNCERTAINTY_KEYS)  # results of older versions lack them
    ev = Evaluator(run.folder, key, gt)
    odometry: list[Any] = []

    def predict(name: str) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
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
    ev.save(last=stamp(last), finished=True)
    return results


def _evaluate_epipolar(run: _Run, opts: ExperimentOptions, names: Sequence[str],
                       gt: Mapping[str, np.ndarray], ground: bool = False) -> dict[str, dict[str, Any]]:
    """Metrics of every sequence of ``names`` predicted by the epipolar engine with the run's final
    checkpoint (its step lengths, or with ``ground`` the road plane's), each sequence with its own
    camera (``calib.txt``)."""
    last = run.folder / "checkpoints" / "last.pt"
    settings = EpipolarSettings(scale="ground" if ground else "pair")
    key = {"config_hash": run.config.config_hash(), "checkpoint": stamp(last), "engine": "epipolar",
           "settings": asdict(settings)}
    ev = Evaluator(run.folder / ("epipolar-ground" if ground else "epipolar"), key, gt)

    def predict(name: str) -> np.ndarray:
        seq = read_sequence(opts.data, name)
        camera = sequence_camera(seq)
        vo = Odometry.from_checkpoint(last, camera=camera, device=opts.device)
        return EpipolarOdometry(vo, camera, settings).predict(seq.frames).poses

    return ev.evaluate(names, predict)


def _evaluate_baseline(name: str, folder: Path, data: Path, names: Sequence[str],
                       gt: Mapping[str, np.ndarray], step: float) -> dict[str, dict[str, Any]]:
    if name == "classical":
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
    return Evaluator(folder, key, gt).evaluate(names, predict)


def _validation_means(results: Mapping[str, Mapping[str, Any]], val: Sequence[str]) -> dict[str, float | None]:
    """The mean ``val_*`` metrics of a baseline over the validation sequences ``val``, the ones the
    runs' histories were validated on (its lines in the compute plot)."""
    return {f"val_{k}": finite(float(np.mean([results[n][k] for n in val])))
            if val and all(results[n].get(k) is not None for n in val) else None
            for k in ("rpe_trans", "rpe_rot", "ate")}


def _training_cost(preset: ExperimentPreset, run_log: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Per config label: the mean over its runs of the epochs trained and the training CPU minutes."""
    out = {}
    for key in preset.configs:
        logs = [r for r in run_log if r["config"] == key]
        if logs:
            out[preset.label(key)] = {"epochs": float(np.mean([r["epochs"] for r in logs])),
                                      "cpu_minutes": float(np.mean([r["cpu_seconds"] for r in logs])) / 60,
                                      "init_cpu_minutes": float(np.mean([r["init_cpu_seconds"] for r in logs])) / 60}
    return out


def run_experiment(opts: ExperimentOptions) -> ExperimentResult:
    """Run (or continue) the experiment described by ``opts``; see :mod:`ramvo.experiment`."""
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
    runs = plan_runs(preset, opts, runs_dir)

    sets = {"train": list(split.train), "test": list(split.test)}
    names = list(dict.fromkeys([*sets["train"], *sets["test"]]))
    gt: dict[str, np.ndarray] = {}
    for name in names:
        poses = read_sequence(data, name).poses
        if poses is None:
            raise ExperimentError(f"sequence {name} of split {split.name!r} has no ground truth "
                                  f"({data / 'poses' / (name + '.txt')}); it cannot be evaluated")
        gt[name] = rebase(poses)
    if preset.compute_plot:  # the validation sequences too, for the compute plot's reference lines
        for name in split.val:
            poses = read_sequence(data, name).poses if name not in gt else None
            if poses is not None:
                gt[name] = rebase(poses)
    step = mean_step_length([gt[n] for n in sets["train"]])

    out = check_output_dir(opts.out, "experiment folder")
    runs_dir.mkdir(exist_ok=True)
    held = (f"validation {' '.join(split.val)}, evaluated" if list(split.test) == list(split.val)
            else f"validation {' '.join(split.val)}; test {' '.join(split.test)}")
    log.info("experiment %s: %s (%s x %s) and %s on split %s (train %s; %s)",
             preset.name, plural(len(runs), "run"), plural(len(preset.configs), "config"),
             plural(opts.seeds, "seed"), plural(len(preset.baselines), "baseline"), split.name,
             " ".join(sets["train"]), held)

    per_sequence: list[dict[str, Any]] = []
    run_log: list[dict[str, Any]] = []
    configs: dict[str, RamvoConfig] = {}
    for i, run in enumerate(runs, 1):
        log.info("[%d/%d] %s seed %d (%s)", i, len(runs), run.key, run.seed, run.folder)
        status = _ensure_trained(run, opts, split.name)
        results = _evaluate_run(run, opts, names, gt)
        configs.setdefault(run.key, run.config)
        history = read_history(run.folder)
        run_log.append({"config": run.key, "seed": run.seed, "run": str(run.folder),
                        "config_hash": run.config.config_hash(), "status": status,
                        "epochs": len(history), "cpu_seconds": cpu_seconds(history),
                        "init_from": None if run.init is None else str(run.init),
                        "init_cpu_seconds": run.init_cpu_seconds})
        per_sequence += _per_sequence(run.key, run.seed, sets, results)
        for suffix in GEOMETRY_ROWS if run.key in preset.geometry else ():
            log.info("%s seed %d: the epipolar engine (%s)", run.key, run.seed, GEOMETRY_ROWS[suffix])
            configs.setdefault(run.key + suffix, run.config)
            per_sequence += _per_sequence(run.key + suffix, run.seed, sets,
                                          _evaluate_epipolar(run, opts, names, gt, ground=suffix == GROUND))
    # the compute plot's reference lines: the baselines on the validation sequences as well
    val = [n for n in split.val if n in gt] if preset.compute_plot else []
    references: dict[str, dict[str, float | None]] = {}
    for name in preset.baselines:
        log.info("baseline %s", name)
        results = _evaluate_baseline(name, out / "baselines" / name, data, list(dict.fromkeys([*names, *val])),
                                     gt, step)
        per_sequence += _per_sequence(name, None, sets, results)
        if val:
            references[preset.label(name)] = _validation_means(results, val)

    rows = result_rows(preset, per_sequence, configs, run_log)
    summary = summarise(preset, rows)
    info = {
        "preset": preset.name,
        "title": preset.title,
        "data": str(data),
        "split": {"name": split.name, "train": split.train, "val": split.val, "test": split.test},
        "seeds": list(range(opts.seeds)),
        "epochs": opts.epochs,
        "overrides": [*preset.overrides, *opts.overrides],
        "training": _training_cost(preset, run_log),
        "init_from": {k: str(v) for k, v in opts.init_from.items()},
        "validation_references": references,
        "constant_step_m": step,
        "configs": list(preset.configs),
        "partial": preset.configs != get_experiment(preset.name).configs,
        "command": opts.command,
    }
    markdown = format_markdown(info, summary, per_sequence, preset)
    files = {"csv": out / "results.csv", "json": out / "results.json", "md": out / "results.md"}
    if preset.compute_plot:
        by_config = {preset.label(k): [r.folder for r in runs if r.key == k] for k in preset.configs}
        # a fine-tuned model's curve starts where the training of its --init-from checkpoint ended
        starts = {preset.label(r.key): r.init_cpu_seconds / 60 for r in runs if r.init is not None}
        files["compute"] = plot_compute(by_config, out / "compute.png", title=preset.title,
                                        references=references, start_minutes=starts)
    write_csv(files["csv"], rows)
    seconds = time.monotonic() - t0
    write_json(files["json"], {**info, "rows": rows, "summary": summary, "per_sequence": per_sequence,
                                "runs": run_log, "seconds": seconds})
    with atomic_open(files["md"], "w", encoding="utf-8") as fh:
        fh.write(markdown)
    return ExperimentResult(out, preset, split, rows, summary, markdown, run_log, seconds, files)


def _per_sequence(key: str, seed: int | None, sets: Mapping[str, list[str]],
                  results: Mapping[str, dict[str, Any]]) -> list[dict[str, Any]]:
    return [{"config": key, "seed": seed, "set": s, "sequence": name, **results[name]}
            for s in SETS for name in sets[s]]


__all__ = ["ExperimentOptions", "ExperimentResult", "default_split", "plan_runs", "run_experiment",
           "split_overrides"]
