"""The recipe of the bundled ``kitti-subset`` weights, as one resumable call.

Two stages, each a preset of its own:

1. the synthetic pretraining ``synth-gt-road`` (:mod:`~ramvo.experiment.pretraining`, 6 epochs
   on the streets rendered along the real drives 04, 06, 08, 09; 10 validates);
2. fold 07 of the leave-one-out recipe ``kitti-subset-road-rehearse-lr1e-4``
   (:mod:`~ramvo.experiment.loo`): train 00, 02, 05 with half of each epoch's pairs drawn from
   stage 1's streets, validation 07, seed 3, 4 epochs (what 6 training CPU-minutes of the AVX2
   reference CPU train), fine-tuning stage 1's last weights.

Stage 2's best validation checkpoint (lowest RPE on 07, the validation drive: it chose the epoch,
and seed 3 among seeds 0-4, see docs/bundled.md), blended with a quarter of stage 1's weights
(:mod:`ramvo.train.blend`; the share chosen by leaving one drive out), is written with what
prediction needs to ``OUT/kitti-subset.pt``: the file that ships as ``ramvo/weights/kitti-subset.pt``.

    ramvo experiment --preset bundled --data KITTI_ROOT --poses KITTI_POSES --out runs/kitti-subset
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..checkpoint import strip_checkpoint
from ..train.blend import blend_checkpoint
from .loo import RECIPES, run_loo
from .pretraining import run_pretraining

__all__ = ["BundledRecipe", "BUNDLED", "train_bundled"]


@dataclass(frozen=True)
class BundledRecipe:
    """The stages of the bundled weights (see the module docstring)."""

    pretraining: str = "synth-gt-road"
    """The stage-1 pretraining (:data:`~ramvo.experiment.pretraining.PRETRAININGS`), its own epochs."""
    recipe: str = "kitti-subset-road-rehearse-lr1e-4"
    fold: str = "07"
    seed: int = 3
    epochs: int = 4
    """Stage 2's epochs, those the shipped fold trained within its budget of training CPU time: the
    preset trains exactly these (no CPU budget), so it repeats the shipped weights' updates on any CPU."""
    blend: float = 0.25
    """Share of stage 1's weights blended into stage 2's checkpoint (:mod:`ramvo.train.blend`;
    0: stage 2's checkpoint as it is); 0.25 chosen by leaving one drive out (docs/bundled.md)."""
    name: str = "kitti-subset"
    """The bundled name, and the file stem of the weights written."""


BUNDLED = BundledRecipe()


def train_bundled(data: Path, poses: Path, out: Path, streets: Path | None = None, cache_dir: Path | None = None,
                  progress: bool = False, max_batches_per_epoch: int | None = None,
                  recipe: BundledRecipe = BUNDLED) -> Path:
    """Train both stages into ``OUT/pretrain`` and ``OUT/finetune`` (each resumes where it was
    interrupted, a finished one is not repeated) and write ``OUT/<name>.pt``; returns its path.

    ``data``: a KITTI root with sequences 00, 02, 05, 07; ``poses``: the folder of the pretraining
    drives' ground-truth poses (or a KITTI root holding it); ``streets``: the rendered streets'
    folder (default ``OUT/streets``), which stage 2 rehearses too where its recipe does.
    """
    out = Path(out)
    streets = Path(streets) if streets else out / "streets"
    pre = run_pretraining(recipe.pretraining, Path(poses), out / "pretrain", streets=streets,
                          cache_dir=cache_dir, progress=progress, max_batches_per_epoch=max_batches_per_epoch,
                          poses_flag="--poses")
    fold, = run_loo(recipe.recipe, Path(data), out / "finetune", seeds=(recipe.seed,), folds=(recipe.fold,),
                    init_from=pre.last_checkpoint, cache_dir=cache_dir, progress=progress,
                    max_batches_per_epoch=max_batches_per_epoch, budget_cpu_s=0.0, epochs=recipe.epochs,
                    streets=streets if RECIPES[recipe.recipe].rehearses else None)
    best, dst = fold / "checkpoints" / "best.pt", out / f"{recipe.name}.pt"
    if recipe.blend > 0:
        return blend_checkpoint(best, pre.last_checkpoint, recipe.blend, dst)
    return strip_checkpoint(best, dst)
