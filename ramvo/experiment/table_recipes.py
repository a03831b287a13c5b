"""How the committed tables of docs/experiments were run on a 2-core CPU, as code.

A *table recipe* (:data:`TABLE_RECIPES`) is the settings a paper table (an experiment preset)
is trained with on the CPU: overrides shared by every run, the table's own ones, those of
single rows, the seeds and epochs, and whether each row first pretrains on the synthetic
streets (its own config on the pretraining ``synth-gt``, for a few epochs) and fine-tunes that.
:func:`run_table` runs one preset with a recipe, resumably (every training resumes, a finished
one is skipped):

    ramvo experiment --preset baselines --recipe cpu-epochs --data KITTI_ROOT --out DIR
    ramvo experiment --preset table2 --recipe pretrained --data KITTI_ROOT --poses KITTI_POSES --out DIR

Defined once here, these settings replace the lists of ``--set`` overrides the tables were
first run with; each table page names the recipe that made it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping, Sequence

from ..errors import ExperimentError
from .presets import get_experiment
from .pretraining import run_pretraining
from .run import ExperimentOptions, ExperimentResult, run_experiment

__all__ = ["TableRecipe", "TABLE_RECIPES", "ANCHORED", "CPU", "table_overrides", "pretraining_overrides",
           "pretrained_rows", "run_table"]

#: The CPU training settings of every table recipe.
CPU = ("batch_size=16", "lr=3e-4", "flip_augment=true", "num_workers=0")

#: ``anchored-256``'s policy and RL settings (:mod:`ramvo.configs`), given to the learned rows
#: (``glimpses-N``, ``ppo-H``) of the pretrained tables.
ANCHORED = ("rl=ppo", "first_location=policy", "anchored=true", "std_init=0.03", "std_min=0.01", "std_max=0.1",
            "rollouts=2", "rl_lr=3e-5", "rl_start_epoch=4", "step_loss=1")

#: Rows whose config equals ``anchored-256`` under the pretrained recipe: they fine-tune the
#: pretraining of ``anchored-256`` itself (``synth-gt``'s config), not one of their own.
ANCHORED_ROWS = ("anchored-256", "glimpses-8", "ppo-256")


def _learned(config: str) -> bool:
    return config.startswith(("glimpses-", "ppo-"))


@dataclass(frozen=True)
class TableRecipe:
    """The CPU settings of a table (see the module docstring)."""

    name: str
    description: str
    presets: tuple[str, ...]
    """The experiment presets it was made for."""
    overrides: tuple[str, ...]
    """Every training of the table, pretrainings included."""
    table: tuple[str, ...] = ()
    """The table's own runs only (not the pretrainings)."""
    per_preset: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Preset -> overrides of every training of that table."""
    per_row: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Config -> overrides of its table runs (``CONFIG:key=value``)."""
    anchored_rows: bool = False
    """The learned rows take :data:`ANCHORED` (in their runs and pretrainings)."""
    epochs: int | None = None
    """Epochs of the table's runs (None: each config's, or its CPU budget ends it)."""
    seeds: int = 3
    pretrain_epochs: int = 0
    """> 0: each row but DeepVO's first pretrains this many epochs on ``synth-gt``'s streets."""


TABLE_RECIPES: dict[str, TableRecipe] = {r.name: r for r in (
    TableRecipe(
        "cpu-epochs", "5 epochs from scratch at batch 16, Adam 3e-4 (policy 1e-5), flips; table2 at 256 hidden "
        "units instead of the paper's 1024 (the KITTI and synthetic tables of docs/experiments; the synthetic ones "
        "ran 4 epochs: --epochs 4)",
        ("table2", "table3", "baselines", "uncertainty", "reinforce-vs-ppo"),
        (*CPU, "rl_lr=1e-5", "precision=auto", "val_every=100"), per_preset={"table2": ("hidden=256",)}, epochs=5),
    TableRecipe(
        "cpu-budget", "12 training CPU-minutes a run from scratch, 256 hidden units, photometric augmentation",
        ("budget",), (*CPU, "hidden=256", "photometric_augment=0.1", "budget_cpu_s=720")),
    TableRecipe(
        "pretrained", "each row pretrained 8 epochs on the synthetic streets along 04, 06, 09 with its own glimpse "
        "policy, then fine-tuned 6 training CPU-minutes on the real pairs; the learned rows with anchored-256's "
        "policy; DeepVO-small from scratch for 2,600 CPU-s (about anchored-256's pretraining and fine-tuning)",
        ("budget", "table2", "table3"), (*CPU, "photometric_augment=0.1"),
        table=("budget_cpu_s=360", "epochs=10000", "val_every=1"),
        per_preset={"budget": ("hidden=256",), "table2": ("hidden=256",)},
        per_row={"anchored-256": ("step_loss=1",), "random-8": ("step_loss=1",),
                 "deepvo-small": ("budget_cpu_s=2600",)},
        anchored_rows=True, pretrain_epochs=8),
)}


def _recipe(name: str, preset: str) -> TableRecipe:
    if name not in TABLE_RECIPES:
        raise ExperimentError(f"unknown table recipe {name!r}; choose one of {', '.join(TABLE_RECIPES)}")
    recipe = TABLE_RECIPES[name]
    if preset not in recipe.presets:
        raise ExperimentError(f"recipe {name!r} is for the presets {', '.join(recipe.presets)}, not {preset!r}")
    return recipe


def _row(recipe: TableRecipe, config: str) -> tuple[str, ...]:
    return ANCHORED if recipe.anchored_rows and _learned(config) else ()


def table_overrides(recipe: TableRecipe, preset: str, configs: Sequence[str]) -> tuple[str, ...]:
    """The ``--set`` overrides of the table's runs: every run's, then each row's own."""
    rows = [f"{c}:{kv}" for c in configs for kv in (*_row(recipe, c), *recipe.per_row.get(c, ()))]
    return (*recipe.overrides, *recipe.per_preset.get(preset, ()), *recipe.table, *rows)


def pretraining_overrides(recipe: TableRecipe, preset: str, config: str) -> tuple[str, ...]:
    """The overrides of a row's own pretraining (on top of ``synth-gt``'s)."""
    return (*recipe.overrides, *recipe.per_preset.get(preset, ()), "val_every=1", *_row(recipe, config))


def pretrained_rows(configs: Sequence[str]) -> list[str]:
    """The rows that pretrain (all but DeepVO's, which sees every pixel from scratch)."""
    return [c for c in configs if not c.startswith("deepvo")]


def run_table(recipe_name: str, opts: ExperimentOptions, poses: Path | None = None,
              pretrain_dir: Path | None = None) -> ExperimentResult:
    """Run the preset ``opts.preset`` with the recipe: its pretrainings first (into
    ``pretrain_dir``, default ``OUT/pretrain``; the streets in ``pretrain_dir/streets``), then the
    table. ``opts``' own overrides and epochs go after the recipe's; its seeds are used as given
    (:attr:`TableRecipe.seeds` is what the committed tables used)."""
    recipe = _recipe(recipe_name, opts.preset)
    preset = get_experiment(opts.preset)
    configs = list(opts.configs or preset.configs)
    init_from: dict[str, Path] = dict(opts.init_from)
    if recipe.pretrain_epochs:
        if poses is None:
            raise ExperimentError(f"recipe {recipe_name!r} pretrains each row on synthetic streets along real "
                                  "drives: give --poses, the folder of their ground-truth poses 04, 06, 09, 10 "
                                  "(e.g. ../shared/data/kitti-poses)")
        root = Path(pretrain_dir) if pretrain_dir is not None else Path(opts.out) / "pretrain"
        for config in pretrained_rows(configs):
            if config in init_from:
                continue
            own = config not in ANCHORED_ROWS
            res = run_pretraining("synth-gt", poses, root / (config if own else "anchored-256"),
                                  streets=root / "streets", epochs=recipe.pretrain_epochs,
                                  config=config if own else None,
                                  overrides=pretraining_overrides(recipe, opts.preset, config) if own else (),
                                  cache_dir=opts.cache_dir, progress=opts.progress,
                                  max_batches_per_epoch=opts.max_batches_per_epoch, poses_flag="--poses")
            init_from[config] = res.last_checkpoint
    overrides = (*table_overrides(recipe, opts.preset, preset.configs), *opts.overrides)
    return run_experiment(replace(opts, overrides=overrides, init_from=init_from,
                                  epochs=opts.epochs if opts.epochs is not None else recipe.epochs))
