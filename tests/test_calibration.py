"""ramvo.calibration and `ramvo calibrate`: a gain per component fitted on drives a model did not train on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import refused, run_main, synthetic_poses

from ramvo.calibration import Calibration, calibrate_checkpoint, fit_calibration, nested_calibrations
from ramvo.checkpoint import load_checkpoint
from ramvo.data.targets import TargetStats
from ramvo.errors import CheckpointError, DataError
from ramvo.geometry import integrate, pose_to_vector, relative_poses, vector_to_pose


def _shrunk(truth: np.ndarray, gain: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """A prediction reading each component of the motion at ``gain`` of its size (plus noise)."""
    v = pose_to_vector(relative_poses(truth)) * gain
    v += np.random.default_rng(seed).normal(0, noise, v.shape) * np.abs(v).mean(0)
    return integrate(vector_to_pose(v), truth[0])


def test_the_fit_undoes_a_known_shrinkage_of_the_rotation_and_leaves_translation_alone():
    read = np.array([0.5, 0.8, 0.4, 0.9, 1.0, 1.1])
    truths = {f"{i:02d}": synthetic_poses(200, seed=i) for i in range(3)}
    preds = {k: _shrunk(t, read) for k, t in truths.items()}
    cal = fit_calibration(truths, preds, "rotation")
    np.testing.assert_allclose(cal.gain[:3], 1 / read[:3], rtol=1e-3)
    np.testing.assert_array_equal(cal.gain[3:], 1.0)
    assert cal.fitted_on == ("00", "01", "02") and cal.pairs == 3 * 199
    # applied to a trajectory, the rotation is the truth's again
    fixed = cal.apply_trajectory(preds["01"])
    np.testing.assert_allclose(pose_to_vector(relative_poses(fixed))[:, :3],
                               pose_to_vector(relative_poses(truths["01"]))[:, :3], atol=1e-6)
    yaw = fit_calibration(truths, preds, "yaw")
    assert yaw.gain[2] == pytest.approx(2.5, rel=1e-3) and np.all(yaw.gain[[0, 1, 3, 4, 5]] == 1.0)
    everything = fit_calibration(truths, preds, "all")
    np.testing.assert_allclose(everything.gain, 1 / read, rtol=1e-3)


def test_an_offset_is_fitted_only_when_asked():
    truths = {"00": synthetic_poses(300, seed=4)}
    v = pose_to_vector(relative_poses(truths["00"]))
    v[:, 1] += 0.002  # a pitch bias
    preds = {"00": integrate(vector_to_pose(v))}
    assert np.all(fit_calibration(truths, preds).offset == 0.0)
    cal = fit_calibration(truths, preds, offset=True)
    assert cal.offset[1] == pytest.approx(-0.002, abs=1e-5) and cal.gain[1] == pytest.approx(1.0, abs=1e-3)


def test_folding_into_the_target_statistics_equals_calibrating_the_output():
    stats = TargetStats(np.array([0.001, -0.002, 0.003, 0.0, 0.01, 0.9]), np.array([0.01, 0.02, 0.03, 0.05, 0.05, 0.3]))
    cal = Calibration(np.array([0.5, 1.1, 1.2, 1.0, 1.0, 0.9]), np.array([0.0, 1e-4, 0.0, 0.0, 0.0, 0.01]))
    z = np.random.default_rng(0).normal(size=(50, 6))
    np.testing.assert_allclose(cal.fold_into(stats).denormalize(z), cal.apply(stats.denormalize(z)), atol=1e-12)


def test_nested_calibrations_never_fit_a_fold_on_its_own_drive():
    truths = {d: synthetic_poses(80, seed=int(d)) for d in ("00", "02", "05", "07")}
    preds = {d: _shrunk(t, np.array([0.6, 0.6, 0.4 + 0.1 * i, 1, 1, 1]), noise=0.1, seed=i)
             for i, (d, t) in enumerate(truths.items())}
    cals = nested_calibrations(truths, preds)
    for d, cal in cals.items():
        assert cal.fitted_on == tuple(o for o in sorted(truths) if o != d)
    assert len({round(float(c.gain[2]), 6) for c in cals.values()}) == 4  # each from other drives


def test_a_component_that_does_not_follow_the_truth_is_refused():
    truths = {"00": synthetic_poses(100, seed=1)}
    v = pose_to_vector(relative_poses(truths["00"]))
    v[:, 2] *= -1  # yaw read the wrong way round
    with pytest.raises(DataError, match="yaw does not follow the truth"):
        fit_calibration(truths, {"00": integrate(vector_to_pose(v))})
    with pytest.raises(DataError, match="unpaired: 00, 01"):
        fit_calibration(truths, {"01": truths["00"]})


def test_a_calibrated_checkpoint_predicts_the_calibrated_motion(tiny_run: Path, tiny_data: Path, tmp_path: Path):
    from ramvo.data.kitti import read_sequence
    from ramvo.predict import Odometry

    src = tiny_run / "checkpoints" / "last.pt"
    cal = Calibration(np.array([0.5, 1.2, 1.3, 1.0, 1.0, 1.0]), fitted_on=("02",), pairs=11)
    dst = calibrate_checkpoint(src, tmp_path / "cal.pt", cal)
    frames = read_sequence(tiny_data, "02").frames
    before = Odometry.from_checkpoint(src).predict(frames).poses
    after = Odometry.from_checkpoint(dst).predict(frames).poses
    np.testing.assert_allclose(after, cal.apply_trajectory(before), atol=1e-5)
    state = load_checkpoint(dst)
    assert state["calibration"]["fitted_on"] == ["02"] and "opt_sup" not in state
    assert state["calibration"]["target_stats_before"] == load_checkpoint(src)["target_stats"]
    with pytest.raises(CheckpointError, match="already calibrated"):
        calibrate_checkpoint(dst, tmp_path / "twice.pt", cal)


def test_the_calibrate_command_fits_on_the_drives_and_writes_the_checkpoint(tiny_run: Path, tiny_data: Path,
                                                                             tmp_path: Path,
                                                                             capsys: pytest.CaptureFixture[str]):
    """On a drive whose truth turns twice as much as the model reads, the command finds the gain 2."""
    import shutil

    from ramvo.data.kitti import read_sequence
    from ramvo.predict import Odometry
    from ramvo.trajectory import write_kitti

    ckpt = tiny_run / "checkpoints" / "last.pt"
    root = tmp_path / "root"
    shutil.copytree(tiny_data / "sequences" / "02", root / "sequences" / "02")
    pred = Odometry.from_checkpoint(ckpt).predict(read_sequence(tiny_data, "02").frames).poses
    (root / "poses").mkdir()
    write_kitti(root / "poses" / "02.txt", Calibration(np.array([2.0, 2.0, 2.0, 1, 1, 1])).apply_trajectory(pred))
    out = tmp_path / "c.pt"
    proc = run_main(capsys, "calibrate", "--checkpoint", ckpt, "--data", root, "--sequences", "02", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "calibration on 02 (11 pairs): roll x2.000, pitch x2.000, yaw x2.000" in proc.stdout, proc.stdout
    assert "02 (fitted on): RPE" in proc.stdout and f"wrote {out}" in proc.stdout
    cal = load_checkpoint(out)["calibration"]
    assert cal["fitted_on"] == ["02"] and cal["gain"][3:] == [1.0, 1.0, 1.0]
    np.testing.assert_allclose(Odometry.from_checkpoint(out).predict(read_sequence(root, "02").frames).poses,
                               read_sequence(root, "02").poses, atol=1e-4)


def test_the_calibrate_command_needs_ground_truth(tiny_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    from conftest import make_kitti

    root = make_kitti(tmp_path / "k", "03", poses=False)
    proc = run_main(capsys, "calibrate", "--checkpoint", tiny_run / "checkpoints" / "last.pt", "--data", root,
                    "--sequences", "03", "--out", tmp_path / "c.pt")
    assert "no ground truth" in refused(proc, "calibrate") and not (tmp_path / "c.pt").exists()


def test_each_fold_is_calibrated_on_the_other_folds_held_out_drives(tiny_run: Path, tiny_data: Path, tmp_path: Path):
    """calibrate_folds: fold XX's checkpoint predicts drive XX; XX's calibration comes from the
    other three drives, whose truths here turn 1.5, 2, 2.5 and 3 times what the model reads."""
    import shutil

    from ramvo.data.kitti import read_sequence
    from ramvo.experiment.loo import CALIBRATED, calibrate_folds
    from ramvo.predict import Odometry
    from ramvo.trajectory import write_kitti

    ckpt = tiny_run / "checkpoints" / "last.pt"
    root, recipe = tmp_path / "root", tmp_path / "recipe"
    (root / "poses").mkdir(parents=True)
    pred = Odometry.from_checkpoint(ckpt).predict(read_sequence(tiny_data, "02").frames).poses
    turn = {"00": 1.5, "02": 2.0, "05": 2.5, "07": 3.0}
    for drive, g in turn.items():
        shutil.copytree(tiny_data / "sequences" / "02", root / "sequences" / drive)
        write_kitti(root / "poses" / f"{drive}.txt", Calibration(np.array([g, g, g, 1, 1, 1])).apply_trajectory(pred))
        (recipe / f"loo-{drive}" / "checkpoints").mkdir(parents=True)
        shutil.copy(ckpt, recipe / f"loo-{drive}" / "checkpoints" / "last.pt")
    cals = calibrate_folds(recipe, root)
    for drive, cal in cals.items():
        others = [o for o in turn if o != drive]
        assert cal.fitted_on == tuple(others)
        # the least-squares gain over the other drives (the same prediction each time)
        expected = sum(turn[o] for o in others) / 3
        np.testing.assert_allclose(cal.gain[:3], expected, rtol=1e-3)
        written = load_checkpoint(recipe / f"loo-{drive}" / "checkpoints" / CALIBRATED)["calibration"]
        assert written["fitted_on"] == others
