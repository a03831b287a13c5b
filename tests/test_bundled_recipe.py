"""ramvo.experiment.bundled: the bundled weights' recipe as one preset (`--preset bundled`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch
from conftest import refused, run_main

from ramvo.configs import RamvoConfig
from ramvo.experiment import bundled
from ramvo.experiment.bundled import BUNDLED, train_bundled
from ramvo.experiment.loo import recipe_config
from ramvo.experiment.pretraining import PRETRAININGS
from ramvo.train.trainer import RUN_LENGTH_FIELDS

WEIGHTS = Path(bundled.__file__).resolve().parents[1] / "weights" / f"{BUNDLED.name}.pt"


def test_the_recipe_is_the_one_that_made_the_shipped_weights():
    """The fine-tuning's config (seed included, how long it ran aside) and split equal what the
    shipped checkpoint stores, its best epoch one of the preset's; stage 1 is the 6-epoch synth-gt-road."""
    state = torch.load(WEIGHTS, map_location="cpu", weights_only=True)
    assert state["split"] == f"loo-{BUNDLED.fold}"
    cfg = recipe_config(BUNDLED.recipe, seed=BUNDLED.seed)
    run_length = {field: getattr(cfg, field) for field in RUN_LENGTH_FIELDS}
    assert cfg == replace(RamvoConfig.from_dict(state["config"]), **run_length)
    assert 1 <= state["epoch"] <= BUNDLED.epochs
    assert state["blend"]["alpha"] == BUNDLED.blend == 0.25  # a quarter of stage 1's weights
    assert (BUNDLED.pretraining, PRETRAININGS[BUNDLED.pretraining].epochs) == ("synth-gt-road", 6)


def test_the_stages_are_chained(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Stage 2 fine-tunes stage 1's last weights on fold 07 with seed 3, rehearsing stage 1's
    streets; its best checkpoint, blended with stage 1's last, is written to OUT/kitti-subset.pt."""
    calls = {}

    class Pre:
        last_checkpoint = tmp_path / "pre-last.pt"

    def pretraining(name, poses, out, **kw):
        calls["pre"] = (name, poses, out, kw.get("streets"))
        return Pre()

    def loo(recipe, data, out, seeds, folds, init_from, **kw):
        calls["loo"] = (recipe, data, out, tuple(seeds), tuple(folds), init_from)
        calls["rehearse"] = kw.get("streets")
        calls["length"] = (kw.get("budget_cpu_s"), kw.get("epochs"))
        fold = out / f"{recipe}-seed{seeds[0]}" / f"loo-{folds[0]}"
        (fold / "checkpoints").mkdir(parents=True)
        return [fold]

    def strip(src, dst):
        calls["strip"] = (Path(src), Path(dst))
        return Path(dst)

    def blend(fine, init, alpha, dst):
        calls["strip"] = (Path(fine), Path(dst))
        calls["blend"] = (Path(init), alpha)
        return Path(dst)

    monkeypatch.setattr(bundled, "run_pretraining", pretraining)
    monkeypatch.setattr(bundled, "run_loo", loo)
    monkeypatch.setattr(bundled, "strip_checkpoint", strip)
    monkeypatch.setattr(bundled, "blend_checkpoint", blend)
    out = train_bundled(tmp_path / "kitti", tmp_path / "poses", tmp_path / "run")
    assert out == tmp_path / "run" / "kitti-subset.pt"
    assert calls["pre"] == ("synth-gt-road", tmp_path / "poses", tmp_path / "run" / "pretrain",
                            tmp_path / "run" / "streets")
    recipe = "kitti-subset-road-rehearse-lr1e-4"
    assert calls["loo"] == (recipe, tmp_path / "kitti", tmp_path / "run" / "finetune", (3,), ("07",),
                            Pre.last_checkpoint)
    assert calls["strip"] == (tmp_path / "run" / "finetune" / f"{recipe}-seed3" / "loo-07" / "checkpoints"
                              / "best.pt", out)
    assert calls["blend"] == (Pre.last_checkpoint, 0.25)  # blended with a quarter of stage 1's last weights
    assert calls["rehearse"] == tmp_path / "run" / "streets"  # the streets stage 1 rendered are rehearsed
    assert calls["length"] == (0.0, 4)  # the shipped fold's epochs, no CPU budget
    train_bundled(tmp_path / "kitti", tmp_path / "poses", tmp_path / "run2", streets=tmp_path / "st")
    assert calls["pre"][3] == calls["rehearse"] == tmp_path / "st"
    plain = bundled.BundledRecipe(pretraining="synth-gt", recipe="kitti-subset", seed=1, epochs=5, blend=0.0)
    calls.pop("blend")
    train_bundled(tmp_path / "kitti", tmp_path / "poses", tmp_path / "run3", recipe=plain)
    assert calls["rehearse"] is None and calls["length"] == (0.0, 5)  # kitti-subset rehearses nothing
    assert "blend" not in calls and calls["strip"][1] == tmp_path / "run3" / "kitti-subset.pt"  # stripped as it is


@pytest.mark.parametrize("extra, word", [(["--set", "lr=1"], "--set"), (["--seed", "1"], "--seed"),
                                         (["--recipe", "anchored"], "--recipe"), (["--seeds", "2"], "--seeds")])
def test_the_preset_refuses_variations(tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
                                       word: str):
    proc = run_main(capsys, "experiment", "--preset", "bundled", "--data", tmp_path, "--out", tmp_path / "o", *extra)
    assert word in refused(proc, "experiment")


def test_poses_belongs_to_the_bundled_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    proc = run_main(capsys, "experiment", "--preset", "baselines", "--data", tmp_path, "--out", tmp_path / "o",
                    "--poses", tmp_path)
    assert "--preset bundled" in refused(proc, "experiment")


def test_missing_pretraining_poses_name_the_flag_to_give(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """Without --poses the poses are looked for in DATA/poses; the refusal names --poses, and
    nothing is written."""
    (tmp_path / "kitti" / "poses").mkdir(parents=True)
    proc = run_main(capsys, "experiment", "--preset", "bundled", "--data", tmp_path / "kitti", "--out", tmp_path / "o")
    assert "--poses" in refused(proc, "experiment", "04.txt", str(tmp_path / "kitti" / "poses"))
    assert not (tmp_path / "o").exists()


def test_every_checkpoint_help_names_the_bundled_models():
    from ramvo.cli import CHECKPOINT_HELP
    from ramvo.predict import PRETRAINED, pretrained_path

    assert all(name in CHECKPOINT_HELP for name in PRETRAINED)
    assert all(pretrained_path(name).is_file() for name in PRETRAINED)
