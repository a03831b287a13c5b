"""Leave one drive out: recipes trained on three of the shared subset's drives, validated on the fourth.

A *recipe* (:data:`RECIPES`) is a config and its overrides, and whether it fine-tunes a
pretraining. :func:`run_loo` trains it once per fold (``loo-00`` ... ``loo-07``: train on
three of 00, 02, 05, 07, validate on the fourth) and seed, each run with the same training
CPU budget, resumably, into ``OUT/RECIPE[-seedS]/loo-XX``. :func:`loo_table` reads such folders: a fold's figures are the mean
of its last three validated epochs (no epoch is chosen by the held-out drive), a recipe's
the mean over its folds, and a recipe trained with several seeds gets the spread of its
seeds' means. The held-out drives here chose the recipes: these are selection figures.
"""

from __future__ import annotations

import re
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..baselines.classical import gt_step_lengths
from ..baselines.constant import constant_motion, mean_step_length
from ..calibration import Calibration, calibrate_checkpoint, nested_calibrations, predict_drives
from ..configs import RamvoConfig, get_config
from ..data.splits import SHARED_SUBSET
from ..errors import ExperimentError
from ..metrics import evaluate
from ..plots.training import read_history
from ..train.trainer import TrainOptions, train
from ..trajectory import read_kitti

__all__ = ["Recipe", "RECIPES", "ROAD_STREETS", "TRAINED_STREETS", "KEYS", "LAST", "recipe_config", "fold_dir", "run_loo", "fold_row", "seed_base",
           "mean_figures", "constant_rows", "speed_figures", "loo_table", "calibrate_folds", "CALIBRATED"]

KEYS = (("val_t_rel", "t_rel %", 1), ("val_r_rel", "r_rel deg/100m", 1), ("val_ate", "ATE m", 2),
        ("val_rpe_trans", "RPE m", 3), ("val_rpe_rot", "RPE deg", 3))
"""(history key, column, digits) of the figures of a fold."""
LAST = 3
"""Validated epochs averaged at the end of a fold."""
BUDGET_CPU_S = 360.0
"""The training CPU seconds of a fold in the recipes' comparison."""


@dataclass(frozen=True)
class Recipe:
    """How a fold is trained: a config, its overrides, and whether it fine-tunes a pretraining."""

    name: str
    config: str
    overrides: tuple[str, ...] = ()
    pretrained: bool = False
    """Whether the recipe starts from a pretraining checkpoint (``init_from`` of :func:`run_loo`)."""
    description: str = ""
    rehearse: tuple[str, ...] = ()
    """Drives of the rendered streets (``streets`` of :func:`run_loo`) its ``rehearse`` share of each
    epoch is drawn from: those its pretraining trained on, never one of the shared subset."""
    rehearse_trained: tuple[str, ...] = ()
    """Drives of the shared subset whose streets (rendered along their whole ground-truth drive)
    are rehearsed too, each only in the folds that train on its real frames: never the held-out
    drive's motion, never 07's (a test drive of the paper)."""

    @property
    def rehearses(self) -> bool:
        """Whether its folds draw a share of each epoch from rendered streets."""
        return bool(self.rehearse or self.rehearse_trained)

    def rehearsal(self, fold: str) -> tuple[str, ...]:
        """The streets fold ``fold`` rehearses."""
        return (*self.rehearse, *(d for d in self.rehearse_trained if d != fold))


ROAD_STREETS = ("04", "06", "08", "09")
"""The streets the pretraining synth-gt-road trained on, which its rehearsing recipes draw from."""
TRAINED_STREETS = ("00", "02", "05")
"""The shared subset's drives whose whole ground-truth motion a fold may rehearse as streets
(those it trains on; 07 is never rendered)."""

RECIPES: dict[str, Recipe] = {r.name: r for r in (
    Recipe("anchored", "anchored-256", description="anchored-256 from scratch"),
    Recipe("anchored-step1", "anchored-256", ("step_loss=1",), description="with deep supervision"),
    Recipe("anchored-step1-static", "anchored-256", ("step_loss=1", "static_augment=0.2"),
           description="and 1 pair in 5 a static one"),
    Recipe("anchored-step1-skip", "anchored-256", ("step_loss=1", "skip_augment=0.3"),
           description="and 3 pairs in 10 spanning two frames (faster motion)"),
    Recipe("anchored-step1-reverse", "anchored-256", ("step_loss=1", "reverse_augment=true"),
           description="and pairs played backwards"),
    Recipe("anchored-step1-pretrain", "anchored-256", ("step_loss=1",), pretrained=True,
           description="anchored-step1 fine-tuning a synthetic pretraining"),
    Recipe("anchored-step1-pretrain-skip", "anchored-256", ("step_loss=1", "skip_augment=0.3"), pretrained=True,
           description="anchored-step1-pretrain with 3 pairs in 10 spanning two frames"),
    Recipe("anchored-step1-pretrain-lr1e-4", "anchored-256", ("step_loss=1", "lr=1e-4"), pretrained=True,
           description="anchored-step1-pretrain at a third of the learning rate"),
    Recipe("kitti-subset", "anchored-256", ("step_loss=1", "static_augment=0.2"), pretrained=True,
           description="the bundled weights' recipe (anchored-step1-static fine-tuning the 14-epoch synthetic "
           "pretraining synth-gt; its runs were once named anchored-step1-pretrain14-static)"),
    Recipe("kitti-subset-wide", "anchored-256", ("step_loss=1", "static_augment=0.2"), pretrained=True,
           description="the bundled recipe's fine-tuning of the pretraining synth-gt-wide (08 as well: 2.4x "
           "the motion at equal updates)"),
    Recipe("kitti-subset-road", "anchored-256", ("step_loss=1", "static_augment=0.2", "road_glimpse=true"),
           pretrained=True, description="kitti-subset-wide with the last glimpse on the road just ahead, fine-tuning "
           "the pretraining synth-gt-road"),
    Recipe("kitti-subset-road-lr1e-4", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "lr=1e-4"), pretrained=True,
           description="kitti-subset-road at a third of the learning rate (the pretraining alone reads two of the "
           "three drives better than its fine-tuning)"),
    Recipe("kitti-subset-road-rehearse", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5"), pretrained=True,
           rehearse=ROAD_STREETS,
           description="kitti-subset-road with half of each epoch's pairs drawn from the streets synth-gt-road "
           "trained on (04, 06, 08, 09), at the same pairs an epoch and budget"),
    Recipe("kitti-subset-road-rehearse-lr1e-4", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4"), pretrained=True,
           rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse at a third of the learning rate"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-allposes", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4"), pretrained=True,
           rehearse=ROAD_STREETS, rehearse_trained=TRAINED_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 rehearsing also the streets along the whole drives of "
           "the fold's real training drives (00, 02, 05 but the held-out one; 07 never): 2.0-2.7x the "
           "motion and 2.3-3.1x the gentle curves (0.1-0.5 deg a frame)"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-rot3", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "rot_weight=3"),
           pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 with the rotation part of the loss weighted 3x"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-skip", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "skip_augment=0.3"),
           pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 with 3 pairs in 10 (real and rehearsed) spanning two "
           "frames: steps up to 2.2 m on the real drives (02, the fastest, reaches 1.54 m a frame)"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-skipreal", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "skip_augment=0.3",
            "skip_rehearsed=false"), pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4-skip with only the real drives' pairs spanning two frames "
           "(the rehearsed streets, up to 1.64 m a frame already, stay one frame apart)"),
    Recipe("kitti-subset-road-rehearse75-lr1e-4", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.75", "lr=1e-4"), pretrained=True,
           rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 with three quarters of each epoch's pairs from the streets"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-window8", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "window=8",
            "window_loss=1"), pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 trained on windows of 8 consecutive pairs with the loss "
           "of each window's summed motion beside the pairs' (what persists along a window costs 8x)"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-window4", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "window=4",
            "window_loss=1"), pretrained=True, rehearse=ROAD_STREETS,
           description="the window8 recipe with windows of 4 (4 stretches of drive a batch instead of 2)"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-ema99", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "ema=0.99"),
           pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 validated and saved as the moving average of its weights "
           "(decay 0.99 an update: about the last 100 updates)"),
    Recipe("kitti-subset-road-rehearse-lr1e-4-units", "anchored-256",
           ("step_loss=1", "static_augment=0.2", "road_glimpse=true", "rehearse=0.5", "lr=1e-4", "init_units=true"),
           pretrained=True, rehearse=ROAD_STREETS,
           description="kitti-subset-road-rehearse-lr1e-4 starting from the pretraining's regressor converted to the "
           "fine-tuning's target units (it starts at the pretraining's own predictions)"),
    Recipe("deepvo-small", "deepvo-small", ("hidden=256", "batch_size=16", "lr=3e-4", "flip_augment=true",
                                            "photometric_augment=0.1", "num_workers=0", "val_every=1"),
           description="the baseline in the same harness, from scratch"),
)}


def _recipe(name: str) -> Recipe:
    if name not in RECIPES:
        raise ExperimentError(f"unknown recipe {name!r}; choose one of {', '.join(RECIPES)}")
    return RECIPES[name]


def recipe_config(recipe: str, budget_cpu_s: float = BUDGET_CPU_S, seed: int | None = None,
                  overrides: Sequence[str] = (), epochs: int = 1000) -> RamvoConfig:
    """The config of a fold of ``recipe``: its overrides, the budget, ``epochs`` (1000: the budget
    ends the run), and ``seed`` (None: the config's)."""
    r = _recipe(recipe)
    extra = [f"budget_cpu_s={budget_cpu_s:g}", f"epochs={epochs}", *([f"seed={seed}"] if seed is not None else [])]
    return get_config(r.config, [*r.overrides, *extra, *overrides])


def fold_dir(out: Path, recipe: str, fold: str, seed: int | None = None) -> Path:
    """``OUT/RECIPE/loo-XX``, or ``OUT/RECIPE-seedS/loo-XX`` for an explicit seed."""
    return Path(out) / f"{recipe}{'' if seed is None else f'-seed{seed}'}" / f"loo-{fold}"


def run_loo(recipe: str, data: Path, out: Path, seeds: Sequence[int | None] = (None,),
            folds: Sequence[str] = SHARED_SUBSET, budget_cpu_s: float = BUDGET_CPU_S,
            init_from: Path | None = None, overrides: Sequence[str] = (), cache_dir: Path | None = None,
            progress: bool = False, max_batches_per_epoch: int | None = None, epochs: int = 1000,
            streets: Path | None = None) -> list[Path]:
    """Train ``recipe`` on every fold and seed (resuming what was interrupted, skipping what is
    done); returns the fold folders. ``streets``: the rendered streets a rehearsing recipe draws
    from (``--streets`` of ``--preset pretrain``)."""
    r = _recipe(recipe)
    if r.pretrained and init_from is None:
        raise ExperimentError(f"recipe {recipe!r} fine-tunes a pretraining: give its checkpoint "
                              "(--init-from CKPT: the checkpoints/last.pt of `ramvo experiment --preset pretrain "
                              "--recipe synth-gt`)")
    if r.rehearses and streets is None:
        raise ExperimentError(f"recipe {recipe!r} rehearses the streets {', '.join(r.rehearse + r.rehearse_trained)}: "
                              "give their folder (--streets DIR, as given to --preset pretrain)")
    if streets is not None and not r.rehearses:
        raise ExperimentError(f"--streets: recipe {recipe!r} rehearses no streets; leave it out")
    leak = sorted((set(r.rehearse) & set(SHARED_SUBSET)) | (set(r.rehearse_trained) - set(TRAINED_STREETS)))
    if leak:  # a guard for new entries of RECIPES
        raise ExperimentError(f"recipe {recipe!r} rehearses {', '.join(leak)}, drives of the shared subset")
    unknown = [f for f in folds if f not in SHARED_SUBSET]
    if unknown:
        raise ExperimentError(f"unknown fold {unknown[0]!r}; the folds are {', '.join(SHARED_SUBSET)}")
    done: list[Path] = []
    for seed in seeds:
        for fold in folds:
            d = fold_dir(out, recipe, fold, seed)
            if not (d / "done").exists():
                resume = (d / "checkpoints" / "last.pt").exists()
                train(recipe_config(recipe, budget_cpu_s, seed, overrides, epochs),
                      TrainOptions(data=Path(data), split=f"loo-{fold}", out=d, epochs=epochs, resume=resume,
                                   init_from=None if resume or not r.pretrained else Path(init_from),  # type: ignore[arg-type]
                                   cache_dir=cache_dir, progress=progress,
                                   max_batches_per_epoch=max_batches_per_epoch,
                                   rehearse=Path(streets) if r.rehearses else None,  # type: ignore[arg-type]
                                   rehearse_drives=r.rehearsal(fold) or None))
                (d / "done").touch()
            done.append(d)
    return done


CALIBRATED = "calibrated.pt"
"""The name of a fold's checkpoint calibrated on the other folds (:func:`calibrate_folds`)."""


def calibrate_folds(recipe_dir: Path, data: Path, axes: str = "rotation", offset: bool = False,
                    checkpoint: str = "last.pt", folds: Sequence[str] = SHARED_SUBSET) -> dict[str, Calibration]:
    """Calibrate each fold of one recipe and seed (``RECIPE_DIR/loo-XX``) on the **other** folds'
    held-out drives: each fold's ``checkpoint`` predicts the drive it left out, and fold XX's
    calibration is fitted on the other folds' predictions of theirs (no drive XX anywhere, and no
    drive a model trained on). Writes ``loo-XX/checkpoints/calibrated.pt`` and returns the
    calibrations by held-out drive."""
    truths: dict[str, np.ndarray] = {}
    preds: dict[str, np.ndarray] = {}
    ckpts = {}
    for fold in folds:
        ckpts[fold] = Path(recipe_dir) / f"loo-{fold}" / "checkpoints" / checkpoint
        if not ckpts[fold].is_file():
            raise ExperimentError(f"fold {fold} of {recipe_dir} has no {checkpoint}: train it first")
        t, p = predict_drives(ckpts[fold], data, [fold])
        truths.update(t)
        preds.update(p)
    cals = nested_calibrations(truths, preds, axes, offset)
    for fold, cal in cals.items():
        calibrate_checkpoint(ckpts[fold], ckpts[fold].with_name(CALIBRATED), cal)
    return cals


# ------------------------------------------------------------------ the table


def fold_row(history: list[dict[str, Any]]) -> dict[str, float]:
    """A fold's figures: the mean over its last :data:`LAST` validated epochs (no choice of
    epoch; the mean damps the swing from one epoch to the next), with its last epoch, CPU
    minutes and training loss."""
    validated = [r for r in history if r.get("val_rpe_trans") is not None]
    if not validated:
        return {}
    tail = validated[-LAST:]
    last = tail[-1]
    row = {key: statistics.fmean(float(r[key]) for r in tail) for key, _, _ in KEYS
           if all(r.get(key) is not None for r in tail)}
    row["epoch"] = float(last["epoch"])
    row["cpu_min"] = sum(float(r.get("cpu_seconds") or 0.0) for r in history) / 60.0
    row["train_loss"] = float(last.get("loss", float("nan")))
    return row


def seed_base(name: str) -> str:
    """The recipe of a folder: ``RECIPE-seedS`` is RECIPE's seed S, ``RECIPE-seedS-6min`` its
    shorter runs; the folder without it is seed 0."""
    return re.sub(r"-seed\d+(?=-\d+min$|$)", "", name)


def mean_figures(rows: list[dict[str, float]]) -> dict[str, float]:
    """The mean of each figure over the rows that have it (a seed's folds, or constant motion's)."""
    return {key: statistics.fmean(r[key] for r in rows if key in r) for key, _, _ in KEYS
            if any(key in r for r in rows)}


def _mean_cells(rows: list[dict[str, float]], spread: list[dict[str, float]] | None = None) -> str:
    """The mean of each figure over the rows that have it, bold; "(n)" where only n have it;
    with ``spread`` (each seed's means), ``± std`` over the seeds."""
    cells = []
    for key, _, digits in KEYS:
        have = [r[key] for r in rows if key in r]
        tag = "" if len(have) == len(rows) else f" ({len(have)})"
        std = ""
        if spread is not None:
            seeds = [s[key] for s in spread if key in s]
            if len(seeds) > 1:
                std = f" ± {statistics.stdev(seeds):.{digits}f}"
        cells.append(f"**{statistics.fmean(have):.{digits}f}**{std}{tag}" if have else "-")
    return " | ".join(cells)


def constant_rows(data: Path) -> list[dict[str, Any]]:
    """Constant motion's figures on each held-out drive, its step from the other three."""
    poses = {f: read_kitti(Path(data) / "poses" / f"{f}.txt") for f in SHARED_SUBSET}
    rows = []
    for fold in poses:
        step = mean_step_length([p for f, p in poses.items() if f != fold])
        d = evaluate(poses[fold], constant_motion(len(poses[fold]), step)).to_dict()
        rows.append({"fold": fold, **{f"val_{k}": d[k] for k in ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot")
                                      if d[k] is not None}})
    return rows


def speed_figures(fold: Path, data: Path) -> dict[str, float]:
    """Speed ratio and correlation of the fold's last validated trajectory (empty without one)."""
    name = fold.name[4:]
    pred_file = fold / "val" / f"{name}.txt"
    if not pred_file.exists():
        return {}
    steps = [gt_step_lengths(read_kitti(f)) for f in (Path(data) / "poses" / f"{name}.txt", pred_file)]
    n = min(len(s) for s in steps)
    true, pred = steps[0][:n], steps[1][:n]
    return {"speed_ratio": float(pred.mean() / true.mean()), "speed_corr": float(np.corrcoef(true, pred)[0, 1])}


@dataclass
class LooTable:
    """What :func:`loo_table` read: the markdown, and the figures the plot draws."""

    markdown: str
    summary: dict[str, list[dict[str, float]]]
    """Recipe -> each seed's mean figures over its folds."""
    curves: dict[str, dict[str, list[list[dict[str, Any]]]]]
    """Recipe -> held-out drive -> its seeds' histories."""
    constant: dict[str, float] | None
    rows: list[dict[str, Any]]
    """Every fold's figures, with its recipe folder and held-out drive."""


def loo_table(runs: Path, data: Path | None = None) -> LooTable:
    """The table of the fold folders ``RUNS/RECIPE/loo-XX`` (see the module docstring); with
    ``data`` (the KITTI root the runs read), constant motion's rows and each fold's speed
    ratio and correlation."""
    recipes = sorted(d for d in Path(runs).iterdir() if d.is_dir() and any(d.glob("loo-*/history.jsonl")))
    if not recipes:
        raise ExperimentError(f"no runs in {runs}: expected <recipe>/loo-XX/history.jsonl")
    speed = data is not None
    extra = " speed ratio | speed corr |" if speed else ""
    lines = ["| recipe | held-out drive | epochs | CPU min | train loss | " + " | ".join(n for _, n, _ in KEYS) + " |"
             + extra, "|---|---|---|---|---|" + "---|" * (len(KEYS) + 2 * speed)]
    curves: dict[str, dict[str, list[list[dict[str, Any]]]]] = {}
    by_seed: dict[str, list[list[dict[str, float]]]] = {}
    all_rows: list[dict[str, Any]] = []
    for recipe in recipes:
        rows = []
        for fold in sorted(recipe.glob("loo-*")):
            if not (fold / "history.jsonl").exists():
                continue
            history = read_history(fold)
            row = fold_row(history)
            if not row:
                continue
            curves.setdefault(seed_base(recipe.name), {}).setdefault(fold.name[4:], []).append(history)
            rows.append(row)
            cells = " | ".join(f"{row[k]:.{d}f}" if k in row else "-" for k, _, d in KEYS) + " |"
            s = speed_figures(fold, data) if speed else {}
            if speed:
                cells += (f" {s['speed_ratio']:.2f} | {s['speed_corr']:.2f} |" if s else " - | - |")
            all_rows.append({"recipe": recipe.name, "drive": fold.name[4:], **row, **s})
            lines.append(f"| {recipe.name} | {fold.name[4:]} | {row['epoch']:.0f} | {row['cpu_min']:.1f} | "
                         f"{row['train_loss']:.3f} | " + cells)
        if rows:
            lines.append(f"| **{recipe.name}** | **mean of {len(rows)}** | | | | " + _mean_cells(rows) + " |"
                         + (" | |" if speed else ""))
            by_seed.setdefault(seed_base(recipe.name), []).append(rows)
    for base, seeds in by_seed.items():  # a recipe run with several seeds: all its folds, the seeds' spread
        if len(seeds) > 1:
            rows = [row for seed in seeds for row in seed]
            lines.append(f"| **{base}, {len(seeds)} seeds** | **mean of {len(rows)}** | | | | "
                         + _mean_cells(rows, [mean_figures(s) for s in seeds]) + " |" + (" | |" if speed else ""))
    constant = None
    if data is not None:
        rows_c = constant_rows(data)
        constant = mean_figures(rows_c)
        for row in rows_c:
            lines.append(f"| constant motion | {row['fold']} | | | | "
                         + " | ".join(f"{row[k]:.{d}f}" if k in row else "-" for k, _, d in KEYS) + " | | |")
        lines.append(f"| **constant motion** | **mean of {len(rows_c)}** | | | | " + _mean_cells(rows_c) + " | | |")
    summary = {base: [mean_figures(rows) for rows in seeds] for base, seeds in by_seed.items()}
    return LooTable("\n".join(lines) + "\n", summary, curves, constant, all_rows)
