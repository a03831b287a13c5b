"""``ramvo experiment``: run a paper table (configs x seeds) and write its results.

    ramvo experiment --preset table2 --data ROOT --seeds 3 --out DIR [--epochs E] [--set k=v]
        [--set CONFIG:k=v] [--init-from CONFIG=CKPT]
    ramvo experiment --preset table2 --recipe cpu-epochs|pretrained --data ROOT --out DIR [--poses DIR]
    ramvo experiment --preset loo [--recipe NAME] --data ROOT --out DIR     (no recipe: the table only)
    ramvo experiment --preset pretrain --recipe synth-gt --data POSES --out DIR
    ramvo experiment --preset bundled --data ROOT --poses POSES --out DIR

Runs are kept in ``DIR/runs`` under their config hash: calling the command again
skips finished trainings, resumes unfinished ones and reuses cached evaluations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

PRESETS_HELP = {
    "table2": "1 centre / 1 random / 4 / 8 / 8 random / 12 glimpses (Table II)",
    "table3": "PPO with 256, 512, 1024 hidden units (Table III)",
    "reinforce-vs-ppo": "8 glimpses with REINFORCE against PPO 1024",
    "uncertainty": "DeepVO-small against ESP-VO-small (log-variance head, Gaussian NLL)",
    "baselines": "PPO 256 against DeepVO-small, classical VO, constant and zero motion",
    "budget": "8 learned, 8 random, 1 centred glimpses and DeepVO-small at equal training CPU time",
    "loo": "a recipe (--recipe) left out one drive at a time on the shared KITTI subset (00, 02, 05, 07)",
    "bundled": "the bundled kitti-subset weights: the pretraining synth-gt-road (--poses), then the loo recipe "
               "kitti-subset-road-rehearse-lr1e-4's fold 07, seed 3; writes OUT/kitti-subset.pt",
    "pretrain": "a synthetic pretraining (--recipe synth-gt, synth-gt-wide or synth-gt-road) on streets along real drives' "
                "poses (--data: KITTI's poses/)",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = "presets:\n" + "\n".join(f"  {k:<17} {v}" for k, v in PRESETS_HELP.items())
    p.add_argument("--preset", required=True, metavar="NAME", help="experiment: " + ", ".join(PRESETS_HELP))
    p.add_argument("--data", required=True, help="dataset root in the KITTI odometry layout")
    p.add_argument("--split", default=None,
                   help="paper, shared-subset, loo-XX, synthetic or train=A,B:val=C (default: paper for full KITTI, shared-subset "
                        "for the project's KITTI excerpt, synthetic otherwise)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="train each config with seeds 0..N-1 (default 1; with a table --recipe, the recipe's: 3)")
    p.add_argument("--out", required=True, help="experiment folder (runs, predictions, results.*)")
    p.add_argument("--epochs", type=int, default=None, help="epochs of every config (default: the config's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of every config (repeatable), e.g. --set batch_size=32")
    p.add_argument("--init-from", dest="init_from", action="append", default=[], metavar="CONFIG=CKPT",
                   help="start every run of CONFIG from the weights of CKPT (a .pt file or a bundled "
                        "name), e.g. a pretraining; repeatable. `--set CONFIG:key=value` overrides one "
                        "config's field")
    p.add_argument("--recipe", default=None, metavar="NAME",
                   help="with --preset loo: the recipe to train (kitti-subset, the bundled weights'; the others: "
                        "ramvo.experiment.loo.RECIPES), then the table of every recipe in --out (without --recipe: "
                        "only the table); --init-from CKPT names the "
                        "pretraining a pretrained recipe fine-tunes, --set budget_cpu_s=S a fold's budget "
                        "(default 360). With a table preset: how it is trained on the CPU (cpu-epochs, cpu-budget, "
                        "pretrained; ramvo.experiment.table_recipes). With --preset pretrain: the pretraining (synth-gt, the bundled "
                        "weights'; synth-gt-wide; synth-gt-road)")
    p.add_argument("--poses", default=None, metavar="DIR",
                   help="with --preset bundled or --recipe pretrained: the ground-truth poses of the pretraining's "
                        "drives (bundled: 04, 06, 08, 09, 10; pretrained: 04, 06, 09, 10) (KITTI's poses/, e.g. "
                        "../shared/data/kitti-poses; bundled's default: "
                        "DATA/poses)")
    p.add_argument("--streets", default=None, metavar="DIR",
                   help="with --preset pretrain or bundled: the folder of the rendered streets, shared by every "
                        "pretraining (default OUT/streets); with --preset loo and a rehearsing recipe: the streets "
                        "it draws from")
    p.add_argument("--seed", type=int, default=None, metavar="S",
                   help="with --preset loo: train only seed S (into RECIPE-seedS; 0 into RECIPE), "
                        "e.g. to run seeds in parallel processes")
    p.add_argument("--folds", nargs="+", default=None, metavar="XX",
                   help="with --preset loo: only these held-out drives (default 00 02 05 07)")
    p.add_argument("--configs", nargs="+", default=[], metavar="NAME",
                   help="only these configs of the preset (default: all), e.g. to run a table in parts; "
                        "with --preset pretrain: one config to train instead of the pretraining's own")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"],
                   help="where the runs train (auto: a CUDA GPU when there is one)")
    p.add_argument("--cache", default=None, help="preprocessing cache folder "
                   "(default: $RAMVO_CACHE, else $XDG_CACHE_HOME/ramvo, else ~/.cache/ramvo)")
    p.add_argument("--max-batches", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys
    from ramvo.errors import ExperimentError
    from ramvo.experiment import ExperimentOptions, run_experiment
    from ramvo.predict import resolve_checkpoint

    from ramvo.experiment.table_recipes import TABLE_RECIPES, run_table

    if args.poses is not None and args.preset != "bundled" and args.recipe is None:
        raise ExperimentError("--poses belongs to --preset bundled and to a table --recipe that pretrains")
    if args.preset == "loo":
        return _run_loo(args)
    if args.preset == "pretrain":
        return _run_pretrain(args)
    if args.preset == "bundled":
        return _run_bundled(args)
    if args.folds is not None or args.seed is not None:
        raise ExperimentError("--seed and --folds belong to --preset loo")
    if args.streets is not None:
        raise ExperimentError("--streets belongs to --preset pretrain or bundled")
    recipe = TABLE_RECIPES.get(args.recipe) if args.recipe is not None else None
    if args.recipe is not None and recipe is None:
        raise ExperimentError(f"unknown table recipe {args.recipe!r}; choose one of {', '.join(TABLE_RECIPES)}")

    init_from = {}
    for text in args.init_from:
        name, sep, ckpt = text.partition("=")
        if not sep or not name.strip() or not ckpt.strip():
            raise ExperimentError(f"--init-from {text!r} is not of the form CONFIG=CKPT "
                                  "(e.g. anchored-256=runs/pretrain/checkpoints/last.pt)")
        init_from[name.strip()] = resolve_checkpoint(ckpt.strip())
    opts = ExperimentOptions(
        preset=args.preset,
        data=Path(args.data),
        out=Path(args.out),
        seeds=args.seeds if args.seeds is not None else (recipe.seeds if recipe is not None else 1),
        split=args.split,
        epochs=args.epochs,
        overrides=tuple(args.overrides),
        configs=tuple(args.configs),
        init_from=init_from,
        device=args.device,
        cache_dir=Path(args.cache) if args.cache else None,
        progress=not args.no_progress,
        max_batches_per_epoch=args.max_batches,
        command="ramvo " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["experiment"] else None,
    )
    if recipe is not None:
        res = run_table(recipe.name, opts, poses=Path(args.poses) if args.poses else None)
    else:
        if args.poses is not None:
            raise ExperimentError("--poses belongs to --preset bundled and to a table --recipe that pretrains")
        res = run_experiment(opts)
    print(res.markdown)
    reused = len(res.runs) - res.trained
    runs = f"{len(res.runs)} run{'' if len(res.runs) == 1 else 's'}"
    baselines = f"{len(res.preset.baselines)} baseline{'' if len(res.preset.baselines) == 1 else 's'}"
    print(f"{res.preset.name}: {runs} ({res.trained} trained or resumed, {reused} reused), "
          f"{baselines}, wall time {_duration(res.seconds)}; "
          f"results in {res.files['md']}, {res.files['csv'].name}, {res.files['json'].name}")
    return 0


def _run_loo(args: argparse.Namespace) -> int:
    """``--preset loo``: train the recipe's folds (resumable), then write and print the table."""
    from ramvo.data.splits import SHARED_SUBSET
    from ramvo.errors import ExperimentError
    from ramvo.experiment.loo import run_loo
    from ramvo.predict import resolve_checkpoint

    out = Path(args.out)
    if args.recipe is None:  # the table of what OUT holds
        if (args.init_from or args.seed is not None or args.folds is not None or args.overrides or args.epochs
                or args.streets is not None):
            raise ExperimentError("--preset loo without --recipe only tables the folds in --out: "
                                  "give --recipe NAME to train (e.g. kitti-subset)")
        if not out.is_dir():
            raise ExperimentError(f"no folder {out}: give --recipe NAME to train one (e.g. kitti-subset), "
                                  "or --out the folder of earlier --preset loo runs to table them")
        return _loo_report(out, args, recipe=None)
    if len(args.init_from) > 1 or any("=" in t for t in args.init_from):
        raise ExperimentError("--preset loo takes one --init-from CKPT: the pretraining its recipe fine-tunes")
    if args.seed is not None and (args.seed < 0 or args.seeds not in (None, 1)):
        raise ExperimentError("--seed S takes one seed S >= 0; leave out --seeds with it")
    seeds: list[int | None] = [None, *range(1, args.seeds or 1)]  # seed 0 is the config's: its folder has no suffix
    if args.seed is not None:
        seeds = [args.seed or None]
    run_loo(args.recipe, Path(args.data), out, seeds, tuple(args.folds or SHARED_SUBSET),
            init_from=resolve_checkpoint(args.init_from[0]) if args.init_from else None,
            overrides=tuple(args.overrides), cache_dir=Path(args.cache) if args.cache else None,
            progress=not args.no_progress, max_batches_per_epoch=args.max_batches, epochs=args.epochs or 1000,
            streets=Path(args.streets) if args.streets else None)
    return _loo_report(out, args, recipe=args.recipe)


def _loo_report(out: Path, args: argparse.Namespace, recipe: str | None) -> int:
    """Write and print the leave-one-out table of the fold folders in ``out``."""
    from ramvo.experiment.loo import loo_table
    from ramvo.fileio import atomic_open, write_json
    from ramvo.plots.loo import plot_loo

    table = loo_table(out, Path(args.data))
    with atomic_open(out / "loo.md") as fh:
        fh.write(table.markdown)
    write_json(out / "results.json", {"recipe": recipe, "data": args.data, "folds": table.rows,
                                      "recipes": table.summary, "constant_motion": table.constant})
    plot_loo(table.summary, table.curves, out / "loo.png", constant=table.constant,
             title="Leave one out: train on three of 00, 02, 05, 07, validate on the fourth")
    print(table.markdown, end="")
    print(f"loo: results in {out / 'loo.md'}, results.json, loo.png")
    return 0


def _run_pretrain(args: argparse.Namespace) -> int:
    """``--preset pretrain``: render the streets a pretraining needs, then train it (both resumable)."""
    from ramvo.errors import ExperimentError
    from ramvo.experiment.pretraining import PRETRAININGS, run_pretraining

    if args.recipe is None:
        raise ExperimentError(f"--preset pretrain needs --recipe NAME ({', '.join(PRETRAININGS)})")
    if args.folds is not None or args.init_from or args.seed is not None:
        raise ExperimentError("--folds, --seed and --init-from belong to --preset loo, not --preset pretrain")
    if len(args.configs) > 1:
        raise ExperimentError("--preset pretrain trains one config: give --configs at most one NAME")
    res = run_pretraining(args.recipe, Path(args.data), Path(args.out),
                          streets=Path(args.streets) if args.streets else None, overrides=tuple(args.overrides),
                          config=args.configs[0] if args.configs else None,
                          cache_dir=Path(args.cache) if args.cache else None, progress=not args.no_progress,
                          max_batches_per_epoch=args.max_batches, epochs=args.epochs)
    print(f"pretrain: {args.recipe} trained {len(res.history)} epochs; its weights: {res.last_checkpoint} "
          f"(fine-tune them with --preset loo --recipe kitti-subset --init-from {res.last_checkpoint})")
    return 0


def _run_bundled(args: argparse.Namespace) -> int:
    """``--preset bundled``: both stages of the bundled weights (resumable), then their file."""
    from ramvo.errors import ExperimentError
    from ramvo.experiment.bundled import BUNDLED, train_bundled

    given = [name for name, value in (("--recipe", args.recipe), ("--folds", args.folds), ("--seed", args.seed),
                                      ("--init-from", args.init_from), ("--set", args.overrides),
                                      ("--configs", args.configs), ("--epochs", args.epochs)) if value]
    if given or args.seeds not in (None, 1):
        raise ExperimentError(f"--preset bundled is one fixed recipe: leave out {', '.join(given) or '--seeds'} "
                              "(train variations with --preset pretrain and --preset loo)")
    data = Path(args.data)
    weights = train_bundled(data, Path(args.poses) if args.poses else data / "poses", Path(args.out),
                            streets=Path(args.streets) if args.streets else None,
                            cache_dir=Path(args.cache) if args.cache else None, progress=not args.no_progress,
                            max_batches_per_epoch=args.max_batches)
    print(f"bundled: the {BUNDLED.name} weights are {weights} (ship them as ramvo/weights/{BUNDLED.name}.pt)")
    return 0


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"
