"""ramvo.experiment.pretraining: the synthetic pretraining as a preset of `ramvo experiment`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import KITTI_POSES, needs_poses, refused, run_history, run_main, tiny_overrides

from ramvo.configs import RamvoConfig
from ramvo.data.splits import SHARED_SUBSET
from ramvo.experiment.pretraining import PRETRAININGS, pretraining_config


def test_no_pretraining_renders_a_drive_of_the_shared_subset():
    for p in PRETRAININGS.values():
        assert not set(p.drives) & set(SHARED_SUBSET), p.name
        assert p.val and not set(p.train) & set(p.val), p.name


def test_the_bundled_pretraining_is_the_shell_scripts_config():
    """synth-gt is what the committed pretraining (docs/runs/pretrain-synth) trained: anchored-256 with step_loss=1, 14 epochs
    on the split train=04,06,09:val=10: the committed run's config but for its CPU budget (2,400 s
    when it was started; a budget only ends a run, and the rerun without one matched it)."""
    p = PRETRAININGS["synth-gt"]
    assert (p.split, p.epochs) == ("train=04,06,09:val=10", 14)
    committed = json.loads((Path(__file__).resolve().parents[1] / "docs" / "runs" / "pretrain-synth"
                            / "config.json").read_text())
    # the file predates later fields, whose defaults keep the old behaviour
    assert pretraining_config("synth-gt", ["budget_cpu_s=2400"]) == RamvoConfig.from_dict(committed)


@needs_poses
def test_the_pretrain_preset_trains_as_the_shell_script_did(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """`--preset pretrain` renders a street along each drive's poses and trains on them exactly as
    `ramvo train --split train=04,06,09:val=10` on the same folder; a second call renders and
    trains nothing."""
    poses = tmp_path / "poses"
    poses.mkdir()
    for drive in PRETRAININGS["synth-gt"].drives:  # the first 6 poses of each drive
        lines = (KITTI_POSES / f"{drive}.txt").read_text().splitlines()[:6]
        (poses / f"{drive}.txt").write_text("\n".join(lines) + "\n")
    sets = [a for o in tiny_overrides() for a in ("--set", o)]
    proc = run_main(capsys, "experiment", "--preset", "pretrain", "--recipe", "synth-gt", "--data", poses,
                    "--out", tmp_path / "pre", "--epochs", 1, *sets, "--no-progress")
    assert proc.returncode == 0, proc.stderr[-2000:]
    streets = tmp_path / "pre" / "streets"
    assert sorted(p.name for p in (streets / "poses").iterdir()) == ["04.txt", "06.txt", "09.txt", "10.txt"]
    assert len(list((streets / "sequences" / "09" / "image_0").glob("*.png"))) == 6
    shell = run_main(capsys, "train", "--config", "anchored-256", "--set", "step_loss=1", "--data", streets,
                     "--split", "train=04,06,09:val=10", "--out", tmp_path / "shell", "--epochs", 1, *sets,
                     "--no-progress")
    assert shell.returncode == 0, shell.stderr[-2000:]
    ours = tmp_path / "pre"
    assert len(run_history(ours)) == 1 and run_history(ours) == run_history(tmp_path / "shell")
    frame = streets / "sequences" / "04" / "image_0" / "000000.png"
    stamps = (frame.stat().st_mtime_ns, (ours / "history.jsonl").stat().st_mtime_ns)
    again = run_main(capsys, "experiment", "--preset", "pretrain", "--recipe", "synth-gt", "--data", poses,
                     "--out", tmp_path / "pre", "--epochs", 1, *sets, "--no-progress")
    assert again.returncode == 0, again.stderr[-2000:]
    assert (frame.stat().st_mtime_ns, (ours / "history.jsonl").stat().st_mtime_ns) == stamps


@pytest.mark.parametrize("args, words", [
    (["--recipe", "nope"], ["unknown pretraining", "synth-gt"]),
    ([], ["--recipe"]),
    (["--recipe", "synth-gt", "--folds", "07"], ["--folds"]),
])
def test_the_pretrain_preset_refuses_bad_arguments(tmp_path: Path, args: list[str], words: list[str],
                                                   capsys: pytest.CaptureFixture[str]):
    proc = run_main(capsys, "experiment", "--preset", "pretrain", "--data", tmp_path, "--out", tmp_path / "o", *args)
    message = refused(proc, "experiment")
    assert all(w in message for w in words), message


def test_missing_poses_are_named_with_the_folder_to_give(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "04.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    proc = run_main(capsys, "experiment", "--preset", "pretrain", "--recipe", "synth-gt", "--data", tmp_path,
                   "--out", tmp_path / "o")
    message = refused(proc, "experiment")
    assert "06.txt, 09.txt, 10.txt" in message and "kitti-poses" in message, message
    assert not (tmp_path / "o" / "streets").exists()


def test_the_bundled_pretraining_weights_are_synth_gt_after_14_epochs():
    """ramvo/weights/synth-gt.pt (the --init-from of the bundled recipe) is the synth-gt preset's
    run: its config, 14 epochs and 2,590 updates, the committed history's validation figures."""
    from ramvo.checkpoint import load_checkpoint
    from ramvo.predict import resolve_checkpoint

    state = load_checkpoint(resolve_checkpoint("synth-gt"))
    assert RamvoConfig.from_dict(state["config"]) == pretraining_config("synth-gt")
    assert (state["epoch"], state["step"]) == (14, 2590) and "opt_sup" not in state
    committed = [json.loads(line) for line in (Path(__file__).resolve().parents[1] / "docs" / "runs"
                                               / "pretrain-synth" / "history-e14.jsonl").read_text().splitlines()]
    assert [r["val_rpe_trans"] for r in state["history"]] == [r["val_rpe_trans"] for r in committed]


def test_the_bundled_road_pretraining_weights_are_synth_gt_road_after_6_epochs():
    """ramvo/weights/synth-gt-road.pt (stage 1 of the bundled weights) is the synth-gt-road preset's
    second committed run: its config, 6 epochs of 440 updates, that history's validation figures."""
    from ramvo.checkpoint import load_checkpoint
    from ramvo.predict import resolve_checkpoint

    state = load_checkpoint(resolve_checkpoint("synth-gt-road"))
    epochs = PRETRAININGS["synth-gt-road"].epochs
    assert RamvoConfig.from_dict(state["config"]) == pretraining_config("synth-gt-road", [f"epochs={epochs}"])
    assert (state["epoch"], state["step"]) == (epochs, epochs * 440) and epochs == 6 and "opt_sup" not in state
    committed = [json.loads(line) for line in (Path(__file__).resolve().parents[1] / "docs" / "runs"
                                               / "pretrain-synth-road" / "history-2.jsonl").read_text().splitlines()]
    assert [r["val_rpe_trans"] for r in state["history"]] == [r["val_rpe_trans"] for r in committed]


def test_the_loo_preset_takes_one_seed_without_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    proc = run_main(capsys, "experiment", "--preset", "loo", "--recipe", "anchored", "--data", tmp_path, "--out",
                   tmp_path / "o", "--seed", 2, "--seeds", 3)
    assert "--seed S takes one seed" in refused(proc, "experiment")
    proc = run_main(capsys, "experiment", "--preset", "table2", "--data", tmp_path, "--out", tmp_path / "o",
                    "--seed", 2)
    assert "--seed" in refused(proc, "experiment")
