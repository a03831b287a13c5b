"""A training budget in CPU seconds (``budget_cpu_s``): what ``ramvo experiment budget`` gives
each model alike."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import tiny_overrides

from ramvo.configs import get_config
from ramvo.errors import PlotError
from ramvo.experiment import EXPERIMENTS, ExperimentOptions, run_experiment
from ramvo.plots.compute import compute_curve, plot_compute
from ramvo.train.trainer import TrainOptions, train


def _options(data: Path, out: Path, cache: Path, **kw: object) -> TrainOptions:
    return TrainOptions(data=data, split="synthetic", out=out, cache_dir=cache, progress=False,
                        device="cpu", max_batches_per_epoch=2, **kw)


def test_budget_ends_training_with_the_epoch_that_reaches_it(tiny_data: Path, cache_dir: Path,
                                                             tmp_path: Path) -> None:
    cfg = get_config("random-8", tiny_overrides(epochs=5, val_every=5, budget_cpu_s=1e-6))
    res = train(cfg, _options(tiny_data, tmp_path / "run", cache_dir))
    assert [r["epoch"] for r in res.history] == [1]
    assert res.history[0]["cpu_seconds"] > 0
    assert res.history[0]["val_rpe_trans"] > 0  # the last epoch is validated, as at the end of `epochs`
    # a resumed run whose budget is spent trains no further
    again = train(cfg, _options(tiny_data, tmp_path / "run", cache_dir, resume=True))
    assert [r["epoch"] for r in again.history] == [1]


def test_no_budget_trains_every_epoch(tiny_data: Path, cache_dir: Path, tmp_path: Path) -> None:
    cfg = get_config("random-8", tiny_overrides(epochs=2, val_every=2))
    res = train(cfg, _options(tiny_data, tmp_path / "run", cache_dir))
    assert [r["epoch"] for r in res.history] == [1, 2]
    xs, ys = compute_curve(res.history, "val_rpe_trans")
    assert len(xs) == 1 and xs[0] * 60 == pytest.approx(sum(r["cpu_seconds"] for r in res.history))
    assert ys == [res.history[1]["val_rpe_trans"]]
    # a fine-tuned run's curve starts after the pretraining it came from
    shifted, _ = compute_curve(res.history, "val_rpe_trans", start_minutes=5.0)
    assert shifted == [pytest.approx(xs[0] + 5.0)]
    png = plot_compute({"tiny": [tmp_path / "run"], "again": [tmp_path / "run"]}, tmp_path / "compute.png",
                       start_minutes={"again": 5.0})
    assert png.stat().st_size > 10_000
    with pytest.raises(PlotError, match="no runs"):
        plot_compute({"tiny": []}, tmp_path / "none.png")


def test_budget_experiment_gives_each_model_the_same_cpu_budget(tiny_data: Path, cache_dir: Path,
                                                                tmp_path: Path) -> None:
    preset = EXPERIMENTS["budget"]
    assert preset.configs == ("anchored-256", "random-8", "center-1", "deepvo-small") and preset.compute_plot
    opts = ExperimentOptions(preset="budget", data=tiny_data, out=tmp_path / "exp", seeds=1,
                             overrides=(*tiny_overrides(), "budget_cpu_s=1e-6"), device="cpu",
                             cache_dir=cache_dir, progress=False, max_batches_per_epoch=1)
    res = run_experiment(opts)
    # the budget, not the 10000 epochs of the preset, ended each training after its first epoch
    assert [r["epochs"] for r in res.runs] == [1, 1, 1, 1]
    assert all(r["cpu_seconds"] > 0 for r in res.runs)
    assert res.files["compute"].stat().st_size > 10_000
    # the baselines on the validation sequences: the reference lines of the compute plot
    refs = json.loads(res.files["json"].read_text())["validation_references"]
    assert list(refs) == ["classical VO (GT scale)", "constant motion", "zero motion"]
    assert all(refs[k]["val_rpe_trans"] > 0 for k in refs)
    assert "| constant motion |" in res.markdown and "| classical VO (GT scale) |" in res.markdown
    assert "RAM-VO: 8 learned glimpses (anchored-256)" in res.markdown and "CPU-min, 1 epochs" in res.markdown
    assert {r["status"] for r in run_experiment(opts).runs} == {"reused"}
