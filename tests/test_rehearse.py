"""Rehearsal: a share of each fine-tuning epoch drawn from other drives (a pretraining's streets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_kitti, refused, run_here, tiny_overrides

from ramvo.configs import get_config
from ramvo.errors import ConfigError, TrainError
from ramvo.train.trainer import TrainOptions, epoch_order, rehearsal_order, train


def test_an_epoch_draws_its_share_from_the_rehearsal_pairs_each_once():
    order = rehearsal_order(40, 100, 0.5, seed=3, epoch=2)
    assert len(order) == 40
    assert int((order >= 40).sum()) == 20 and int((order >= 140).sum()) == 0
    assert len(set(order.tolist())) == 40
    assert torch.equal(order, rehearsal_order(40, 100, 0.5, seed=3, epoch=2))
    assert not torch.equal(order, rehearsal_order(40, 100, 0.5, seed=3, epoch=3))
    # a second epoch draws other rehearsal pairs
    later = rehearsal_order(40, 100, 0.5, seed=3, epoch=3)
    assert set(order[order >= 40].tolist()) != set(later[later >= 40].tolist())


def test_fewer_rehearsal_pairs_than_asked_for_repeat_evenly():
    order = rehearsal_order(10, 2, 0.5, seed=0, epoch=0)
    drawn = order[order >= 10].tolist()
    assert len(order) == 10 and len(drawn) == 5
    assert sorted([drawn.count(10), drawn.count(11)]) == [2, 3]


def test_no_share_is_a_permutation_of_the_own_pairs():
    order = rehearsal_order(12, 50, 0.0, seed=1, epoch=0)
    assert sorted(order.tolist()) == list(range(12))
    with pytest.raises(TrainError, match="fraction"):
        rehearsal_order(12, 50, 1.0, seed=1, epoch=0)


@pytest.mark.parametrize("value", ["1", "1.5", "-0.1"])
def test_the_share_is_a_fraction_below_one(value):
    with pytest.raises(ConfigError, match="rehearse"):
        get_config("anchored-256", [f"rehearse={value}"])


def _seqs(root: Path, names, cache: Path):
    from ramvo.data.cache import build_cache
    from ramvo.data.preprocess import PreprocessSettings

    settings = PreprocessSettings(width=320, height=96)
    return [build_cache(root, n, cache_dir=cache, settings=settings, progress=False) for n in names]


def test_statistics_weigh_each_sequence_by_its_share(tiny_data, cache_dir):
    from ramvo.data.dataset import stats_from_sequences

    a, b = _seqs(tiny_data, ("00", "01"), cache_dir)
    img, tgt = stats_from_sequences([a, b])
    img1, tgt1 = stats_from_sequences([a, b], weights=[2.0, 2.0])
    assert img1.to_dict() == pytest.approx(img.to_dict()) and np.allclose(tgt1.mean, tgt.mean)
    alone_img, alone_tgt = stats_from_sequences([a])
    img0, tgt0 = stats_from_sequences([a, b], weights=[1.0, 0.0])
    assert img0.mean == pytest.approx(alone_img.mean) and np.allclose(tgt0.mean, alone_tgt.mean)
    assert np.allclose(tgt0.std, alone_tgt.std)
    assert not np.allclose(tgt.mean, alone_tgt.mean)
    from ramvo.errors import DataError

    with pytest.raises(DataError, match="one weight"):
        stats_from_sequences([a, b], weights=[1.0])


@pytest.fixture(scope="module")
def streets(tmp_path_factory):
    """Two other drives, 20 and 21 (faster than tiny_data's: 1.5 m a frame), in a root of their own."""
    root = tmp_path_factory.mktemp("streets")
    for i, name in enumerate(("20", "21")):
        make_kitti(root, name, n=14, size=(320, 96), seed=10 + i)
    return root


def _opts(data: Path, out: Path, cache: Path, **kw) -> TrainOptions:
    kw.setdefault("max_batches_per_epoch", 2)
    return TrainOptions(data=data, split="synthetic", out=out, cache_dir=cache, progress=False, device="cpu",
                        epochs=1, **kw)


def test_a_rehearsing_run_trains_on_the_mixture_and_records_it(tiny_data, cache_dir, streets, tmp_path):
    cfg = get_config("ppo-256", tiny_overrides(rehearse=0.5))
    res = train(cfg, _opts(tiny_data, tmp_path / "run", cache_dir, rehearse=streets))
    state = torch.load(res.last_checkpoint, weights_only=True)
    assert state["rehearse"] == [str(streets), ["20", "21"]]
    plain = train(get_config("ppo-256", tiny_overrides()), _opts(tiny_data, tmp_path / "plain", cache_dir))
    other = torch.load(plain.last_checkpoint, weights_only=True)
    assert other["rehearse"] is None
    assert state["target_stats"] != other["target_stats"]  # the streets' motion is in the statistics
    one = train(get_config("ppo-256", tiny_overrides(rehearse=0.5)),
                _opts(tiny_data, tmp_path / "one", cache_dir, rehearse=streets, rehearse_drives=("21",)))
    assert torch.load(one.last_checkpoint, weights_only=True)["rehearse"] == [str(streets), ["21"]]


def test_the_epoch_order_without_rehearsal_is_unchanged(tiny_data, cache_dir, tmp_path):
    from ramvo.train.trainer import Trainer

    t = Trainer(get_config("ppo-256", tiny_overrides()), _opts(tiny_data, tmp_path / "run", cache_dir))
    t._load_data()
    assert torch.equal(torch.cat(t._batches()), epoch_order(len(t.train_set), t.cfg.seed, 0)[:8])


def test_a_rehearsing_epoch_reads_rehearsal_pairs(tiny_data, cache_dir, streets, tmp_path):
    from ramvo.train.trainer import Trainer

    t = Trainer(get_config("ppo-256", tiny_overrides(rehearse=0.5)),
                _opts(tiny_data, tmp_path / "run", cache_dir, rehearse=streets, max_batches_per_epoch=None))
    t._load_data()
    order = torch.cat(t._batches())
    assert t.own_pairs == 22 and len(t.train_set) == 22 + 26
    assert len(order) == 22 and int((order >= 22).sum()) == 11


@pytest.mark.parametrize("rehearsed", [True, False])
def test_skip_rehearsed_decides_whether_the_streets_skip(tiny_data, cache_dir, streets, tmp_path, rehearsed):
    from ramvo.data.dataset import stats_from_sequences
    from ramvo.train.trainer import Trainer

    cfg = get_config("ppo-256", tiny_overrides(rehearse=0.5, skip_augment=0.3, skip_rehearsed=rehearsed))
    t = Trainer(cfg, _opts(tiny_data, tmp_path / "run", cache_dir, rehearse=streets))
    t._load_data()
    n, m = len(t.train_seqs), len(t.rehearse_seqs)
    assert t.train_set.skipping == [True] * n + [rehearsed] * m
    weights = [0.5 / t.own_pairs] * n + [0.5 / sum(len(s) - 1 for s in t.rehearse_seqs)] * m
    _, expected = stats_from_sequences([*t.train_seqs, *t.rehearse_seqs], skip=[0.3] * n + [0.3 * rehearsed] * m,
                                       weights=weights)
    np.testing.assert_allclose(t.target_stats.mean, expected.mean, rtol=1e-12)


def test_rehearsal_needs_its_drives_and_a_share(tiny_data, cache_dir, streets, tmp_path):
    with pytest.raises(TrainError, match=r"rehearse=0.5 .*--rehearse DIR"):
        train(get_config("ppo-256", tiny_overrides(rehearse=0.5)), _opts(tiny_data, tmp_path / "a", cache_dir))
    with pytest.raises(TrainError, match=r"rehearse=0\)"):
        train(get_config("ppo-256", tiny_overrides()), _opts(tiny_data, tmp_path / "b", cache_dir, rehearse=streets))
    with pytest.raises(TrainError, match="no drive 99"):
        train(get_config("ppo-256", tiny_overrides(rehearse=0.5)),
              _opts(tiny_data, tmp_path / "c", cache_dir, rehearse=streets, rehearse_drives=("99",)))
    bare = make_kitti(tmp_path / "bare", "30", n=4, size=(320, 96), poses=False)
    with pytest.raises(TrainError, match=r"drive 30 has no ground-truth poses"):
        train(get_config("ppo-256", tiny_overrides(rehearse=0.5)),
              _opts(tiny_data, tmp_path / "d", cache_dir, rehearse=bare, rehearse_drives=("30",)))
    with pytest.raises(TrainError, match=r"--rehearse-drives .*--rehearse DIR"):
        train(get_config("ppo-256", tiny_overrides()), _opts(tiny_data, tmp_path / "e", cache_dir,
                                                             rehearse_drives=("20",)))
    for name in "acde":
        assert not (tmp_path / name).exists()


def test_a_held_out_drive_is_never_rehearsed(tiny_data, cache_dir, tmp_path):
    # tiny_data's 02 validates the synthetic split: rehearsing it would train on its motion
    with pytest.raises(TrainError, match="drive 02 is a validation or test drive"):
        train(get_config("ppo-256", tiny_overrides(rehearse=0.5)),
              _opts(tiny_data, tmp_path / "run", cache_dir, rehearse=tiny_data))


def test_the_cli_refuses_a_missing_rehearsal_folder(tiny_data, tmp_path):
    proc = run_here("train", "--config", "ppo-256", "--data", tiny_data, "--split", "synthetic",
                    "--out", tmp_path / "run", "--rehearse", tmp_path / "nowhere")
    refused(proc, "train", "nowhere")
    proc = run_here("train", "--config", "ppo-256", "--data", tiny_data, "--split", "synthetic",
                    "--out", tmp_path / "run", "--rehearse-drives", "04")
    refused(proc, "train", "--rehearse DIR")
    assert not (tmp_path / "run").exists()


def test_a_rehearsing_recipe_needs_its_streets(tiny_run, tmp_path):
    ckpt = tiny_run / "checkpoints" / "last.pt"
    proc = run_here("experiment", "--preset", "loo", "--recipe", "kitti-subset-road-rehearse", "--data", tmp_path,
                    "--out", tmp_path / "loo", "--init-from", ckpt)
    refused(proc, "experiment", "--streets DIR")
    proc = run_here("experiment", "--preset", "loo", "--recipe", "kitti-subset", "--data", tmp_path,
                    "--out", tmp_path / "loo", "--init-from", ckpt, "--streets", tmp_path)
    refused(proc, "experiment", "rehearses no streets")
    assert not (tmp_path / "loo").exists()


def test_the_committed_rehearsal_runs_are_the_recipe():
    """docs/runs/loo-rehearse trained what the recipe kitti-subset-road-rehearse trains (seed 0's config)."""
    import json

    from ramvo.configs import RamvoConfig
    from ramvo.experiment.loo import RECIPES, recipe_config

    path = Path(__file__).resolve().parents[1] / "docs" / "runs" / "loo-rehearse"
    committed = json.loads((path / "kitti-subset-road-rehearse-loo-07-config.json").read_text())
    assert RamvoConfig.from_dict(committed) == recipe_config("kitti-subset-road-rehearse")
    # the second pretraining run's folds: the lr 1e-4 recipe at the budget scaled to their CPU
    committed = json.loads((path / "kitti-subset-road-rehearse-lr1e-4-pretrain2-loo-07-config.json").read_text())
    assert RamvoConfig.from_dict(committed) == recipe_config("kitti-subset-road-rehearse-lr1e-4", budget_cpu_s=156)
    from ramvo.experiment.pretraining import PRETRAININGS

    # the streets its pretraining trained on (not the one that validated it)
    for name in ("kitti-subset-road-rehearse", "kitti-subset-road-rehearse-lr1e-4",
                 "kitti-subset-road-rehearse75-lr1e-4"):
        assert RECIPES[name].rehearse == PRETRAININGS["synth-gt-road"].train


def test_a_fold_rehearses_the_streets_of_the_drives_it_trains_on(monkeypatch, tmp_path):
    """-allposes: each fold rehearses the pretraining's streets and those along the whole drives of
    its real training drives, never the held-out drive's nor 07's; run_loo hands them to the trainer."""
    from ramvo.data.splits import SHARED_SUBSET
    from ramvo.experiment import loo

    recipe = "kitti-subset-road-rehearse-lr1e-4-allposes"
    seen: dict[str, tuple[str, ...]] = {}

    def fake_train(cfg, opts):
        seen[opts.split] = opts.rehearse_drives
        opts.out.mkdir(parents=True)

    monkeypatch.setattr(loo, "train", fake_train)
    loo.run_loo(recipe, tmp_path, tmp_path / "loo", init_from=tmp_path / "init.pt", streets=tmp_path)
    for fold in SHARED_SUBSET:
        drives = seen[f"loo-{fold}"]
        assert drives == loo.RECIPES[recipe].rehearsal(fold)
        assert set(drives) == set(loo.ROAD_STREETS) | (set(loo.TRAINED_STREETS) - {fold})
        assert fold not in drives and "07" not in drives


def test_a_recipe_rehearsing_07_is_refused(monkeypatch, tmp_path):
    from ramvo.errors import ExperimentError
    from ramvo.experiment import loo

    monkeypatch.setitem(loo.RECIPES, "bad", loo.Recipe("bad", "anchored-256", ("rehearse=0.5",),
                                                       rehearse=loo.ROAD_STREETS, rehearse_trained=("05", "07")))
    monkeypatch.setattr(loo, "train", lambda cfg, opts: pytest.fail("trained"))
    with pytest.raises(ExperimentError, match="rehearses 07, drives of the shared subset"):
        loo.run_loo("bad", tmp_path, tmp_path / "loo", streets=tmp_path)
