"""ramvo.experiment.table_recipes: how the committed tables were trained, as `--recipe` of a table preset."""

from __future__ import annotations

import argparse
import json
import re
import shlex
from pathlib import Path

import pytest
from conftest import refused, run_main

from ramvo.cli import experiment as cli
from ramvo.experiment import table_recipes
from ramvo.experiment.presets import get_experiment
from ramvo.experiment.run import ExperimentOptions, plan_runs
from ramvo.experiment.table_recipes import ANCHORED, TABLE_RECIPES, run_table, table_overrides

DOCS = Path(__file__).resolve().parents[1] / "docs" / "experiments"


def _configs(preset: str, overrides, epochs, seeds) -> dict:
    opts = ExperimentOptions(preset=preset, data=Path("."), out=Path("."), seeds=seeds, epochs=epochs,
                             overrides=tuple(overrides))
    return {(r.key, r.seed): r.config.to_dict() for r in plan_runs(get_experiment(preset), opts, Path("r"))}


@pytest.mark.parametrize("page", sorted(p.name for p in DOCS.glob("*.md")
                                        if re.match(r"(kitti-subset|synthetic)-(table2|table3|baselines|uncertainty|"
                                                    r"reinforce-vs-ppo)\.md", p.name)))
def test_cpu_epochs_builds_the_configs_of_each_committed_table(page: str):
    """Each page opens with the `ramvo experiment` call that made it; the recipe builds the same
    config for every row and seed (bf16 then, `auto` now: bf16 on the AMX CPU that ran them)."""
    text = (DOCS / page).read_text()
    call = re.search(r"Made by `(ramvo experiment [^`]+)`", text).group(1)
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    args = parser.parse_args(shlex.split(call)[2:])
    recipe = TABLE_RECIPES["cpu-epochs"]
    if args.recipe is not None:  # made by the recipe itself: its committed results name the runs' configs
        assert args.recipe == "cpu-epochs"
        source = re.search(r"\]\(\.\./runs/([^)]+/results\.json)\)", text).group(1)
        committed_runs = json.loads((DOCS.parent / "runs" / source).read_text())["runs"]
        opts = ExperimentOptions(preset=args.preset, data=Path("."), out=Path("."), seeds=recipe.seeds,
                                 epochs=args.epochs if args.epochs is not None else recipe.epochs,
                                 overrides=table_overrides(recipe, args.preset, get_experiment(args.preset).configs))
        hashes = {(r.key, r.seed): r.config.config_hash()
                  for r in plan_runs(get_experiment(args.preset), opts, Path("r"))}
        assert committed_runs and all(hashes[(r["config"], r["seed"])] == r["config_hash"] for r in committed_runs)
        return
    committed = _configs(args.preset, args.overrides, args.epochs, args.seeds)
    ours = _configs(args.preset, table_overrides(recipe, args.preset, get_experiment(args.preset).configs),
                    args.epochs if args.epochs != recipe.epochs else recipe.epochs, recipe.seeds)
    for config in committed.values():
        assert config["precision"] == "bf16"
        config["precision"] = "auto"
    assert ours == committed


def test_the_pretrained_recipe_gives_the_learned_rows_the_anchored_policy():
    recipe = TABLE_RECIPES["pretrained"]
    configs = _configs("table2", table_overrides(recipe, "table2", get_experiment("table2").configs), None, 1)
    for (row, _), config in configs.items():
        assert config["hidden"] == 256 and config["budget_cpu_s"] == 360
        if row.startswith("glimpses-"):
            assert (config["rl"], config["anchored"], config["rollouts"], config["step_loss"]) == ("ppo", True, 2, 1.0)
        else:
            assert not config["anchored"], row
    assert configs[("random-8", 0)]["step_loss"] == 1.0
    assert len(ANCHORED) == 10
    budget = _configs("budget", table_overrides(recipe, "budget", get_experiment("budget").configs), None, 1)
    assert budget[("deepvo-small", 0)]["budget_cpu_s"] == 2600 and budget[("anchored-256", 0)]["budget_cpu_s"] == 360


def test_the_pretrained_recipe_pretrains_every_row_but_deepvo_then_fine_tunes_it(tmp_path: Path,
                                                                                monkeypatch: pytest.MonkeyPatch):
    """Every row but DeepVO's gets an 8-epoch pretraining: anchored-256 its own config's (that of
    synth-gt), the others their own config with the table's settings; the table fine-tunes each."""
    pretrained, seen = [], {}

    class Res:
        def __init__(self, out: Path) -> None:
            self.last_checkpoint = out / "checkpoints" / "last.pt"

    def pretraining(name, poses, out, streets=None, epochs=None, config=None, overrides=(), **kw):
        pretrained.append((name, Path(out).name, epochs, config, tuple(overrides), Path(streets).name))
        return Res(Path(out))

    def experiment(opts):
        seen["opts"] = opts
        return "result"

    monkeypatch.setattr(table_recipes, "run_pretraining", pretraining)
    monkeypatch.setattr(table_recipes, "run_experiment", experiment)
    opts = ExperimentOptions(preset="budget", data=tmp_path, out=tmp_path / "t", seeds=3)
    assert run_table("pretrained", opts, poses=tmp_path / "poses") == "result"
    names = {p[1]: p for p in pretrained}
    assert set(names) == {"anchored-256", "random-8", "center-1"}
    assert names["anchored-256"] == ("synth-gt", "anchored-256", 8, None, (), "streets")
    assert names["random-8"][3] == "random-8" and "val_every=1" in names["random-8"][4]
    assert "hidden=256" in names["center-1"][4] and "budget_cpu_s=360" not in names["center-1"][4]
    init = seen["opts"].init_from
    assert set(init) == {"anchored-256", "random-8", "center-1"}
    assert init["random-8"] == tmp_path / "t" / "pretrain" / "random-8" / "checkpoints" / "last.pt"
    assert "deepvo-small:budget_cpu_s=2600" in seen["opts"].overrides and seen["opts"].seeds == 3


def test_table_recipes_refuse_what_they_were_not_made_for(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    proc = run_main(capsys, "experiment", "--preset", "table2", "--recipe", "cpu-budget", "--data", tmp_path,
                    "--out", tmp_path / "o")
    assert "budget" in refused(proc, "experiment")
    proc = run_main(capsys, "experiment", "--preset", "table2", "--recipe", "nope", "--data", tmp_path,
                    "--out", tmp_path / "o")
    assert "cpu-epochs" in refused(proc, "experiment")
    proc = run_main(capsys, "experiment", "--preset", "table3", "--recipe", "pretrained", "--data", tmp_path,
                    "--out", tmp_path / "o")
    assert "--poses" in refused(proc, "experiment")
