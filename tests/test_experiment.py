"""``ramvo experiment``: every preset end to end on tiny data, reuse, resume and errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import refused, run_main, tiny_overrides

from ramvo.configs import get_config
from ramvo.errors import ConfigError, DataError, ExperimentError
from ramvo.experiment import (
    EXPERIMENTS,
    ExperimentOptions,
    default_split,
    run_experiment,
)

# hidden, height and width reach deepvo-small too
OVERRIDES = tuple(tiny_overrides())


def _opts(data: Path, out: Path, cache: Path, preset: str, **kw: object) -> ExperimentOptions:
    base: dict[str, object] = dict(preset=preset, data=data, out=out, seeds=1, epochs=1, overrides=OVERRIDES,
                                   device="cpu", cache_dir=cache, progress=False, max_batches_per_epoch=1)
    base.update(kw)
    return ExperimentOptions(**base)  # type: ignore[arg-type]


def _mtimes(out: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in sorted((out / "runs").glob("*/checkpoints/*.pt"))}


@pytest.fixture(scope="module")
def experiments(tiny_data: Path, cache_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """Each preset run once, one seed, one epoch of one batch."""
    done = {}
    for name in EXPERIMENTS:
        out = tmp_path_factory.mktemp(f"exp-{name}")
        done[name] = (out, run_experiment(_opts(tiny_data, out, cache_dir, name)))
    return done


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_preset_writes_results_and_reuses_runs(name, experiments, tiny_data, cache_dir):
    out, res = experiments[name]
    preset = EXPERIMENTS[name]
    n_rows = len(preset.entries) * 2  # x {train, test}
    assert len(res.rows) == n_rows
    assert {r["status"] for r in res.runs} == {"trained"}
    assert len(res.runs) == len(preset.configs)

    with open(out / "results.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n_rows
    assert {r["set"] for r in rows} == {"train", "test"}
    assert all(float(r["ate"]) >= 0 and float(r["rpe_trans"]) >= 0 for r in rows)
    assert all(r["t_rel"] == "" for r in rows)  # 12-frame sequences: no 100 m segment
    assert {r["sequences"] for r in rows if r["set"] == "train"} == {"00 01"}
    data = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert data["split"]["name"] == "synthetic" and data["seeds"] == [0]
    assert [s["config"] for s in data["summary"]] == list(preset.entries)
    md = (out / "results.md").read_text(encoding="utf-8")
    assert md == res.markdown
    for key in preset.entries:
        assert f"| {preset.label(key)} |" in md
    assert "undefined for sequences shorter than 100 m" in md
    assert "the overrides hidden=32, glimpses=3 apply to every configuration" in md
    for run in res.runs:
        folder = Path(run["run"])
        assert folder.parent == out / "runs" and folder.name.startswith(run["config"] + "-")
        assert folder.name.endswith(run["config_hash"])
        assert sorted(p.name for p in (folder / "pred").glob("*.txt")) == ["00.txt", "01.txt", "02.txt"]
        assert (folder / "evaluation.json").exists()

    before = _mtimes(out)
    again = run_experiment(_opts(tiny_data, out, cache_dir, name))
    assert {r["status"] for r in again.runs} == {"reused"}
    assert _mtimes(out) == before
    assert again.rows == res.rows


def test_uncertainty_preset_reports_the_calibration_of_espvo_only(experiments):
    _, res = experiments["uncertainty"]
    by_config = {r["config"]: r for r in res.rows if r["set"] == "test"}
    espvo, deepvo = by_config["espvo-small"], by_config["deepvo-small"]
    assert 0.0 <= espvo["sigma1"] <= espvo["sigma2"] <= 100.0
    assert deepvo["sigma1"] is None and deepvo["sigma2"] is None
    md = res.markdown
    assert "within 1 and 2 predicted standard deviations" in md
    assert "| ESP-VO (small) |" in md.split("Predicted uncertainty")[1]
    assert "| DeepVO (small) |" not in md.split("Predicted uncertainty")[1].split("Notes:")[0]
    # the tables without an uncertainty model have no calibration table
    _, table3 = experiments["table3"]
    assert "Predicted uncertainty" not in table3.markdown and table3.rows[0]["sigma1"] is None


def test_each_seed_and_epoch_count_is_its_own_run(tiny_data, tmp_path):
    from ramvo.experiment.run import plan_runs

    preset = EXPERIMENTS["reinforce-vs-ppo"]
    opts = _opts(tiny_data, tmp_path, tmp_path, preset.name, seeds=3, epochs=7)
    runs = plan_runs(preset, opts, tmp_path / "runs")
    assert [(r.key, r.seed) for r in runs] == [(c, s) for c in preset.configs for s in range(3)]
    assert all(r.config.epochs == 7 and r.config.seed == r.seed and r.config.hidden == 32 for r in runs)
    assert len({r.folder for r in runs}) == 6
    assert all(r.folder.name == f"{r.key}-{r.config.config_hash()}" for r in runs)
    longer = plan_runs(preset, _opts(tiny_data, tmp_path, tmp_path, preset.name, seeds=3, epochs=8),
                        tmp_path / "runs")
    assert not {r.folder for r in runs} & {r.folder for r in longer}


def test_mean_and_std_over_seeds_in_the_table():
    from ramvo.experiment import format_markdown
    from ramvo.experiment.report import result_rows, summarise

    preset = EXPERIMENTS["reinforce-vs-ppo"]
    cfg = get_config("ppo-1024", OVERRIDES)
    metrics = {"t_rel": None, "r_rel": None, "rpe_trans": 0.1, "rpe_rot": 0.2}
    per_sequence = [
        {"config": key, "seed": seed, "set": s, "sequence": seq, **metrics,
         "ate": 1.0 + seed + (key == "glimpses-8")}
        for key in preset.configs for seed in (0, 1) for s, seq in (("train", "00"), ("test", "02"))
    ]
    # a second, long test sequence (t_rel defined), only in the per-sequence table and the test means
    per_sequence += [{"config": key, "seed": seed, "set": "test", "sequence": "03", **metrics,
                      "t_rel": 5.0 + seed, "r_rel": 2.0, "ate": 1.0 + seed + (key == "glimpses-8")}
                     for key in preset.configs for seed in (0, 1)]
    runs = [{"config": k, "seed": s, "run": f"runs/{k}-{s}", "config_hash": "abc", "status": "trained"}
            for k in preset.configs for s in (0, 1)]
    rows = result_rows(preset, per_sequence, {k: cfg for k in preset.configs}, runs)
    summary = summarise(preset, rows)
    ppo = summary[1]
    assert ppo["test_ate"] == pytest.approx(1.5) and ppo["test_ate_std"] == pytest.approx(2 ** -0.5)
    assert ppo["train_t_rel"] is None and ppo["train_t_rel_std"] is None
    assert ppo["test_t_rel"] == pytest.approx(5.5)  # the mean over the sequences where it is defined
    info = {"preset": preset.name, "title": preset.title, "data": "d", "seeds": [0, 1], "epochs": 3,
            "overrides": [], "constant_step_m": 1.0,
            "split": {"name": "paper", "train": ["00"], "val": ["02"], "test": ["02", "03"]}}
    md = format_markdown(info, summary, per_sequence, preset)
    assert "| REINFORCE 1024 |" in md and "**1.500** ± 0.707" in md and "2.500 ± 0.707" in md
    assert "2 seeds (0, 1)" in md and "mean ± std over seeds" in md
    assert "| Method | Data % | Seq. 02 RPE [m] | Seq. 02 RPE [deg] | Seq. 03 t_rel [%] |" in md
    assert "undefined for sequences shorter than 100 m (00 02)" in md


def test_baselines_preset_notes_gt_scale(experiments):
    out, res = experiments["baselines"]
    assert "ground truth" in res.markdown and "classical VO (GT scale)" in res.markdown
    kinds = {s["config"]: s["kind"] for s in res.summary}
    assert kinds == {"ppo-256": "ramvo", "ppo-256+epipolar": "ramvo", "ppo-256+ground": "ramvo",
                     "deepvo-small": "deepvo", "classical": "baseline", "constant": "baseline", "zero": "baseline"}
    # the epipolar row: the same run's step lengths, the essential matrix's rotation, every pixel read
    assert "| RAM-VO (PPO 256) + epipolar geometry |" in res.markdown
    epi = next(s for s in res.summary if s["config"] == "ppo-256+epipolar")
    learned = next(s for s in res.summary if s["config"] == "ppo-256")
    assert epi["data_fraction"] == 1.0 and learned["data_fraction"] < 0.5 and epi["params"] == learned["params"]
    assert epi["test_rpe_rot"] != learned["test_rpe_rot"]
    run = Path(res.runs[0]["run"])
    assert (run / "epipolar" / "pred" / "02.txt").exists() and (run / "epipolar" / "evaluation.json").exists()
    # the ground row: the same rotations, the road plane's steps (the rendered road is 1.65 m down)
    assert "| RAM-VO (PPO 256) + epipolar geometry + ground-plane scale |" in res.markdown
    ground = next(s for s in res.summary if s["config"] == "ppo-256+ground")
    assert ground["data_fraction"] == 1.0 and ground["test_rpe_rot"] == pytest.approx(epi["test_rpe_rot"], abs=1e-3)
    assert ground["test_rpe_trans"] < epi["test_rpe_trans"]
    assert (run / "epipolar-ground" / "pred" / "02.txt").exists()
    zero = next(s for s in res.summary if s["config"] == "zero")
    const = next(s for s in res.summary if s["config"] == "constant")
    assert zero["params"] == 0 and zero["n_seeds"] == 1 and zero["test_ate_std"] is None
    assert const["test_rpe_trans"] < zero["test_rpe_trans"]
    for name in ("classical", "constant", "zero"):
        assert (out / "baselines" / name / "pred" / "02.txt").exists()


def test_lost_evaluation_is_redone_without_training(experiments, tiny_data, cache_dir):
    out, res = experiments["table3"]
    folder = Path(res.runs[0]["run"])
    (folder / "evaluation.json").unlink()
    (folder / "pred" / "02.txt").unlink()
    before = _mtimes(out)
    again = run_experiment(_opts(tiny_data, out, cache_dir, "table3"))
    assert [r["status"] for r in again.runs] == ["reused"] * 3
    assert _mtimes(out) == before
    assert (folder / "pred" / "02.txt").exists()
    assert again.rows == res.rows


def test_unfinished_run_is_resumed(tiny_data, cache_dir, tmp_path):
    from ramvo.checkpoint import load_checkpoint
    from ramvo.train.trainer import TrainOptions, train

    cfg = get_config("glimpses-8", OVERRIDES).replace(seed=0, epochs=2)
    folder = tmp_path / "runs" / f"glimpses-8-{cfg.config_hash()}"
    train(cfg, TrainOptions(data=tiny_data, split="synthetic", out=folder, epochs=1, cache_dir=cache_dir,
                            progress=False, device="cpu", max_batches_per_epoch=1))
    assert load_checkpoint(folder / "checkpoints" / "last.pt")["epoch"] == 1
    assert load_checkpoint(folder / "checkpoints" / "last.pt")["config"]["epochs"] == 1  # --epochs is stored
    res = run_experiment(_opts(tiny_data, tmp_path, cache_dir, "reinforce-vs-ppo", epochs=2,
                               configs=("glimpses-8",)))
    assert [(r["config"], r["status"]) for r in res.runs] == [("glimpses-8", "resumed")]
    assert load_checkpoint(folder / "checkpoints" / "last.pt")["epoch"] == 2
    assert [s["config"] for s in res.summary] == ["glimpses-8"]


def test_cli_prints_table_and_wall_time(experiments, tiny_data, cache_dir, capsys):
    from ramvo.cli import main

    out, _ = experiments["table2"]
    argv = ["experiment", "--preset", "table2", "--data", str(tiny_data), "--out", str(out), "--epochs", "1",
            "--cache", str(cache_dir), "--device", "cpu", "--no-progress", "--max-batches", "1"]
    for o in OVERRIDES:
        argv += ["--set", o]
    import sys

    saved = sys.argv
    sys.argv = ["ramvo", *argv]  # what the console script sees
    try:
        assert main(argv) == 0
    finally:
        sys.argv = saved
    text = capsys.readouterr().out
    assert "| 1 glimpse at center |" in text and "| 12 glimpses |" in text
    assert "6 runs (0 trained or resumed, 6 reused)" in text and "wall time" in text
    # results.md names the command that made it, and its results.json
    made = (out / "results.md").read_text().splitlines()[4]
    assert made.startswith("Made by `ramvo experiment --preset table2 --data ") and "results.json" in made
    assert json.loads((out / "results.json").read_text())["command"].endswith("--set lr=0.001")


def test_default_split(tiny_data, tmp_path):
    assert default_split(tiny_data) == "synthetic"
    for names, expected in ((["00", "02", "05", "07"], "shared-subset"),
                            ([f"{i:02d}" for i in range(11)], "paper")):
        root = tmp_path / expected
        for n in names:
            (root / "sequences" / n / "image_0").mkdir(parents=True)
        assert default_split(root) == expected


@pytest.mark.parametrize(
    "changes, error, words",
    [
        ({"preset": "table9"}, ExperimentError, "table2"),
        ({"seeds": 0}, ExperimentError, "--seeds"),
        ({"epochs": 0}, ExperimentError, "--epochs"),
        ({"overrides": ("seed=3",)}, ExperimentError, "--seeds"),
        ({"overrides": ("epochs=3",)}, ExperimentError, "--epochs"),
        ({"overrides": ("hiden=3",)}, ConfigError, "hiden"),
        ({"split": "nope"}, DataError, "nope"),
        ({"configs": ("ppo-256", "deepvo")}, ExperimentError, "deepvo"),
    ],
)
def test_bad_options_fail_before_any_work(changes, error, words, tiny_data, cache_dir, tmp_path):
    out = tmp_path / "exp"
    opts = _opts(tiny_data, out, cache_dir, changes.pop("preset", "table3"), **changes)
    with pytest.raises(error, match=words):
        run_experiment(opts)
    assert not out.exists()


def test_missing_data_folder(tmp_path, cache_dir):
    with pytest.raises(DataError, match="does not exist"):
        run_experiment(_opts(tmp_path / "nowhere", tmp_path / "exp", cache_dir, "table3"))


def test_cli_error_is_one_line(tmp_path, capsys):
    proc = run_main(capsys, "experiment", "--preset", "table9", "--data", tmp_path, "--out", tmp_path / "x")
    refused(proc, "experiment", "unknown experiment preset 'table9'")


def test_init_from_starts_every_seed_from_the_checkpoint(tiny_data, cache_dir, tmp_path):
    """``--init-from CONFIG=CKPT``: the runs of that config fine-tune the checkpoint's weights (lr 1e-12
    keeps them), in folders of their own, and the report counts the checkpoint's CPU time."""
    import torch

    from ramvo.checkpoint import load_checkpoint
    from ramvo.train.trainer import TrainOptions, checkpoint_cpu_seconds, train

    pre = tmp_path / "pretrain"
    train(get_config("random-8", OVERRIDES), TrainOptions(
        data=tiny_data, split="synthetic", out=pre, epochs=1, cache_dir=cache_dir, progress=False,
        device="cpu", max_batches_per_epoch=1))
    ckpt = pre / "checkpoints" / "last.pt"
    init = load_checkpoint(ckpt)
    assert checkpoint_cpu_seconds(init) > 0
    opts = _opts(tiny_data, tmp_path / "exp", cache_dir, "table2", seeds=2, configs=("random-8", "center-1"),
                 overrides=(*OVERRIDES, "random-8:lr=1e-12"), init_from={"random-8": ckpt})
    res = run_experiment(opts)
    fine = [r for r in res.runs if r["config"] == "random-8"]
    scratch = [r for r in res.runs if r["config"] == "center-1"]
    assert len(fine) == 2 and all("-from-" in Path(r["run"]).name for r in fine)
    assert all(r["init_from"] == str(ckpt) and r["init_cpu_seconds"] == checkpoint_cpu_seconds(init) for r in fine)
    assert all(r["init_from"] is None and "-from-" not in Path(r["run"]).name for r in scratch)
    for r in fine:  # lr 1e-12 (random-8 only): the fine-tuned weights are the checkpoint's
        tuned = load_checkpoint(Path(r["run"]) / "checkpoints" / "last.pt")
        assert tuned["config"]["lr"] == 1e-12
        assert all(torch.allclose(v.float(), init["model"][k].float(), rtol=0, atol=1e-8)
                   for k, v in tuned["model"].items())
    centre = load_checkpoint(Path(scratch[0]["run"]) / "checkpoints" / "last.pt")
    assert centre["config"]["lr"] == 1e-3  # the CONFIG:key=value override reached random-8 only
    text = (tmp_path / "exp" / "results.md").read_text(encoding="utf-8")
    assert f"every seed fine-tunes the weights of `{ckpt}`" in text
    assert "of the pretraining it starts from" in text and "random-8:lr=1e-12" in text
    # the same options again reuse both; without --init-from random-8 is a run of its own
    again = run_experiment(opts)
    assert {r["status"] for r in again.runs} == {"reused"}
    plain = run_experiment(replace_opts(opts, init_from={}, seeds=1))
    assert {r["config"]: r["status"] for r in plain.runs} == {"random-8": "trained", "center-1": "reused"}


def replace_opts(opts: ExperimentOptions, **changes: object) -> ExperimentOptions:
    from dataclasses import replace

    return replace(opts, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"overrides": ("deepvo:lr=1",)}, "'deepvo' is not a config of this experiment"),
        ({"overrides": ("center-1:seed=1",)}, "--seeds"),
        ({"overrides": ("center-1:hiden=1",)}, "hiden"),
        ({"init_from": {"deepvo": Path("x.pt")}}, "'deepvo' is not a config of experiment"),
        ({"init_from": {"center-1": Path("missing.pt")}}, "no such checkpoint file"),
    ],
)
def test_bad_per_config_options_fail_before_any_work(changes, words, tiny_data, cache_dir, tmp_path):
    out = tmp_path / "exp"
    with pytest.raises((ExperimentError, ConfigError), match=words):
        run_experiment(_opts(tiny_data, out, cache_dir, "table2", **changes))
    assert not out.exists()


def test_cli_init_from_needs_config_and_checkpoint(tiny_data, tmp_path, capsys):
    proc = run_main(capsys, "experiment", "--preset", "table2", "--data", tiny_data, "--out", tmp_path / "x",
                    "--init-from", "runs/x.pt")
    refused(proc, "experiment", "--init-from 'runs/x.pt' is not of the form CONFIG=CKPT")
