"""The engine comparison's readout of how the motion was read."""

from __future__ import annotations

import numpy as np
import pytest

from ramvo.errors import ExperimentError
from ramvo.experiment.engines import engine_rows, format_engines, motion_readout, step_ratios
from ramvo.geometry import integrate, pose_to_vector, relative_poses, vector_to_pose


def _drive(n: int = 200) -> np.ndarray:
    rng = np.random.default_rng(0)
    v = np.zeros((n - 1, 6))
    v[:, 2] = np.radians(rng.uniform(-1.5, 1.5, n - 1))  # yaw, all bands
    v[:, 5] = rng.uniform(0.2, 1.2, n - 1)
    return integrate(vector_to_pose(v))


def test_readout_of_a_perfect_prediction_is_one():
    gt = _drive()
    r = motion_readout(gt, gt)
    assert r["scale_err"] == pytest.approx(0.0, abs=1e-9) and r["slow_ratio"] == pytest.approx(1.0)
    assert all(r[k] == pytest.approx(1.0) for k in r if k.startswith("yaw_"))


def test_readout_sees_halved_gentle_yaw_and_a_kept_speed():
    gt = _drive()
    v = pose_to_vector(relative_poses(gt))
    gentle = np.abs(np.degrees(v[:, 2])) < 0.5
    v[gentle, 2] *= 0.5  # gentle curves read at half their rate
    v[:, 5] = np.median(v[:, 5]) * 1.0  # a typical speed everywhere
    r = motion_readout(gt, integrate(vector_to_pose(v)))
    assert r["yaw_0.1-0.25"] == pytest.approx(0.5, abs=1e-6) and r["yaw_0.25-0.5"] == pytest.approx(0.5, abs=1e-6)
    assert r["yaw_0.5-1"] == pytest.approx(1.0, abs=1e-6)
    assert r["slow_ratio"] > 1.5  # slow pairs read at the typical speed
    assert r["scale_err"] > 0.1


@pytest.mark.slow
def test_step_ratios_skip_missing_steps_and_pairs_that_hardly_move():
    truth = np.array([1.0, 0.5, 0.01, 2.0, 0.8])
    found, ratio = step_ratios([1.1, None, 0.02, 1.0, 0.8], truth)
    assert found.tolist() == [True, False, True, True, True]
    np.testing.assert_allclose(ratio, [1.1, 0.5, 1.0])  # the 1 cm pair does not count


def test_engine_rows_on_a_rendered_drive(tiny_run, tiny_data):
    ckpt = tiny_run / "checkpoints" / "last.pt"
    rows = engine_rows({"02": ckpt}, tiny_data, {"02": ["00", "01"]}, ("learned", "learned-planar", "epipolar",
                                                                       "classical-gt", "constant"))
    by = {r["engine"]: r for r in rows}
    assert set(by) == {"learned", "learned-planar", "epipolar", "classical-gt", "constant"}
    # the planar prior changes the rotations only: the same steps, another trajectory
    assert by["learned-planar"]["scale_err"] == pytest.approx(by["learned"]["scale_err"], rel=1e-9)
    assert by["learned-planar"]["rpe_rot"] != by["learned"]["rpe_rot"]
    assert by["classical-gt"]["scale_err"] == pytest.approx(0.0, abs=1e-6)
    assert by["epipolar"]["rpe_rot"] < by["learned"]["rpe_rot"]
    # the epipolar engine's steps are the learned model's: the same scale error
    assert by["epipolar"]["scale_err"] == pytest.approx(by["learned"]["scale_err"], rel=1e-6)
    assert "| 02 | RAM-VO alone |" in format_engines(rows)


def test_the_ground_row_and_a_learned_baselines_row(tiny_run, tiny_data):
    """The road plane's row reads the steps of the rendered drive better than the barely trained
    model; a learned baseline's row predicts with its own fold checkpoint (here the same one,
    so the same figures) and is refused without one."""
    ckpt = tiny_run / "checkpoints" / "last.pt"
    rows = engine_rows({"02": ckpt}, tiny_data, {"02": ["00", "01"]}, ("learned", "deepvo-small", "epipolar-ground"),
                       baselines={"deepvo-small": {"02": ckpt}})
    by = {r["engine"]: r for r in rows}
    assert by["epipolar-ground"]["scale_err"] < by["learned"]["scale_err"]
    assert by["deepvo-small"]["ate"] == pytest.approx(by["learned"]["ate"], rel=1e-9)
    assert "| 02 | DeepVO-small alone |" in format_engines(rows)
    with pytest.raises(ExperimentError, match="deepvo-small"):
        engine_rows({"02": ckpt}, tiny_data, {"02": ["00", "01"]}, ("deepvo-small",))


def test_format_seeds_gives_each_seed_the_mean_over_seeds_and_the_paired_difference():
    from ramvo.experiment.engines import format_seeds

    def rows(alone: list[float], calibrated: list[float]) -> list[dict]:
        out = []
        for drive, a, c in zip(("00", "02"), alone, calibrated):
            out += [{"drive": drive, "engine": "learned", "label": "RAM-VO alone", "t_rel": a, "ate": 2 * a},
                    {"drive": drive, "engine": "calibrated", "label": "calibrated", "t_rel": c, "ate": 2 * c}]
        return out

    md = format_seeds({"s0": rows([10.0, 30.0], [8.0, 26.0]), "s1": rows([20.0, 40.0], [19.0, 35.0])})
    assert "| s0 | RAM-VO alone | 20.0 | - | 40.00 |" in md and "| s1 | calibrated | 27.0 |" in md
    # over seeds: 20 and 30 -> 25.0 ± 7.1; calibrated 17 and 27; the paired differences -3 and -3
    assert "| RAM-VO alone | 25.0 ± 7.1 | - | 50.00 ± 14.14 |" in md
    assert "| Δ calibrated | -3.0 ± 0.0 | - | -6.00 ± 0.00 |" in md
