"""The leave-one-out table (ramvo.experiment.loo.loo_table; `ramvo experiment --preset loo`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import KITTI, needs_kitti, run_history

from ramvo.experiment.loo import loo_table


def _fold(folder: Path, rpe: list[float]) -> None:
    folder.mkdir(parents=True)
    with open(folder / "history.jsonl", "w") as f:
        for epoch, value in enumerate(rpe, 1):
            f.write(json.dumps({"epoch": epoch, "loss": 1.0 / epoch, "cpu_seconds": 60.0, "val_ate": 10 * value,
                                "val_rpe_trans": value, "val_rpe_rot": 2 * value, "val_t_rel": None}) + "\n")


def _table(runs: Path) -> str:
    return loo_table(runs).markdown


def test_a_fold_is_the_mean_of_its_last_three_epochs_and_a_recipe_the_mean_of_its_folds(tmp_path: Path):
    _fold(tmp_path / "a" / "loo-00", [0.9, 0.5, 0.4, 0.3, 0.2])  # last three: 0.3
    _fold(tmp_path / "a" / "loo-02", [0.8, 0.5])                  # fewer epochs: both, 0.65
    _fold(tmp_path / "b" / "loo-00", [0.1, 0.9, 0.9, 0.9])        # the best epoch is not chosen: 0.9
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in _table(tmp_path).splitlines()}
    assert "| 5 | 5.0 | 0.200 | - | - | 3.00 | 0.300 | 0.600 |" in rows[("a", "00")]
    assert "| 0.650 |" in rows[("a", "02")]
    assert "**0.475**" in rows[("**a**", "**mean of 2**")]  # (0.3 + 0.65) / 2
    assert "**0.900**" in rows[("**b**", "**mean of 1**")]


def test_a_recipe_with_several_seeds_gets_a_row_over_all_their_folds(tmp_path: Path):
    _fold(tmp_path / "a-6min" / "loo-00", [0.2])
    _fold(tmp_path / "a-seed1-6min" / "loo-00", [0.4])
    _fold(tmp_path / "a-seed1-6min" / "loo-02", [0.6])
    _fold(tmp_path / "ab-6min" / "loo-00", [0.9])  # another recipe, not a seed of a
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:2]): line for line in _table(tmp_path).splitlines()}
    assert "**0.400**" in rows[("**a-6min, 2 seeds**", "**mean of 3**")]  # (0.2 + 0.4 + 0.6) / 3
    assert not any("ab-6min, " in key[0] for key in rows)


@needs_kitti
def test_constant_motion_rows_from_the_other_three_drives(tmp_path: Path):
    from ramvo.trajectory import read_kitti, write_kitti

    _fold(tmp_path / "a" / "loo-07", [0.3, 0.2, 0.1])
    half = read_kitti(KITTI / "poses" / "07.txt")
    half[:, :3, 3] *= 0.5  # the last validation saw the car at half its speed
    (tmp_path / "a" / "loo-07" / "val").mkdir()
    write_kitti(tmp_path / "a" / "loo-07" / "val" / "07.txt", half)
    from conftest import run_cli

    proc = run_cli("experiment", "--preset", "loo", "--data", KITTI, "--out", tmp_path)  # the table only
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = (tmp_path / "loo.md").read_text()
    assert table in proc.stdout and (tmp_path / "loo.png").stat().st_size > 0
    assert json.loads((tmp_path / "results.json").read_text())["folds"][0]["drive"] == "07"
    assert "| 0.200 | 0.400 | 0.50 | 1.00 |" in next(line for line in table.splitlines() if line.startswith("| a | 07 |"))
    # 07's constant motion: the mean step of 00, 02 and 05, as in the budget table (0.401 m, 14.33 m)
    row = next(line for line in table.splitlines() if line.startswith("| constant motion | 07 |"))
    assert "| 14.33 | 0.401 | 1.725 |" in row
    assert "(3)" in next(line for line in table.splitlines() if "**constant motion**" in line)  # t_rel: 3 drives


def test_the_loo_plot_names_seeds_and_missing_drives_and_refuses_no_recipe(tmp_path: Path):
    from ramvo.errors import PlotError
    from ramvo.plots.loo import _label, plot_loo

    history = [{"epoch": 1, "cpu_seconds": 60.0, "val_rpe_trans": 0.3}, {"epoch": 2, "cpu_seconds": 60.0,
                                                                          "val_rpe_trans": 0.2}]
    summary = {"a": [{"val_rpe_trans": 0.2}, {"val_rpe_trans": 0.3}], "b": [{"val_rpe_trans": 0.4, "val_t_rel": 30.0}]}
    curves = {"a": {"00": [history, history], "02": [history]}, "b": {"00": [history]}}
    assert _label("a", summary, curves, 2) == "a (2 seeds)"
    assert _label("b", summary, curves, 2) == "b (1 of 2 drives)"
    png = plot_loo(summary, curves, tmp_path / "loo.png", constant={"val_rpe_trans": 0.35})
    assert png.stat().st_size > 10_000
    with pytest.raises(PlotError, match="no recipes"):
        plot_loo({"a": []}, {}, tmp_path / "none.png")


@pytest.fixture(scope="module")
def loo_root(tmp_path_factory) -> Path:
    """Four tiny rendered drives named like the shared subset's (00, 02, 05, 07)."""
    from ramvo.synth import synthesize

    root = tmp_path_factory.mktemp("loo-root")
    synthesize(root, ["00", "02", "05", "07"], 8, seed=5, workers=2)
    return root


def test_the_loo_preset_trains_a_fold_as_the_shell_harness_does(loo_root: Path, tmp_path: Path):
    """`ramvo experiment --preset loo` trains fold 07 exactly as the `ramvo train` call that made the
    committed leave-one-out runs (docs/runs/loo/commands.txt: same config, same split, same figures
    to the last digit), then tables it with constant motion's row."""
    from conftest import run_cli, tiny_overrides

    sets = [a for o in tiny_overrides() for a in ("--set", o)]
    proc = run_cli("experiment", "--preset", "loo", "--recipe", "anchored-step1", "--data", loo_root,
                   "--out", tmp_path / "loo", "--folds", "07", "--epochs", 2, *sets, "--no-progress",
                   timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| anchored-step1 | 07 | 2 |" in proc.stdout and "| constant motion | 07 |" in proc.stdout
    shell = run_cli("train", "--config", "anchored-256", "--set", "step_loss=1", "--data", loo_root,
                    "--split", "loo-07", "--out", tmp_path / "shell", "--epochs", 2, "--set", "budget_cpu_s=360",
                    *sets, "--no-progress", timeout=600)
    assert shell.returncode == 0, shell.stderr[-2000:]
    ours = tmp_path / "loo" / "anchored-step1" / "loo-07"
    assert (ours / "done").exists() and json.loads((tmp_path / "loo" / "results.json").read_text())["folds"]
    assert run_history(ours) == run_history(tmp_path / "shell")
    # a second call finds the fold done and trains nothing
    stamp = (ours / "history.jsonl").stat().st_mtime_ns
    from ramvo.experiment.loo import run_loo

    run_loo("anchored-step1", loo_root, tmp_path / "loo", folds=("07",), overrides=tiny_overrides(), epochs=2)
    assert (ours / "history.jsonl").stat().st_mtime_ns == stamp


def test_a_pretrained_recipe_needs_its_pretraining(tmp_path: Path):
    from conftest import refused, run_here

    proc = run_here("experiment", "--preset", "loo", "--recipe", "kitti-subset", "--data", tmp_path,
                   "--out", tmp_path / "o")
    assert "--init-from" in refused(proc, "experiment")


def test_the_table_only_call_refuses_training_flags_and_a_missing_folder(tmp_path: Path):
    from conftest import refused, run_here

    proc = run_here("experiment", "--preset", "loo", "--data", tmp_path, "--out", tmp_path, "--folds", "07")
    assert "--recipe" in refused(proc, "experiment")
    proc = run_here("experiment", "--preset", "loo", "--data", tmp_path, "--out", tmp_path / "none")
    assert "no folder" in refused(proc, "experiment", str(tmp_path / "none"))
