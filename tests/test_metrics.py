"""Tests of ramvo.metrics: KITTI devkit t_rel/r_rel, ATE, RPE, evaluate."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from conftest import KITTI_POSES, PREDICTIONS, needs_predictions
from scipy.spatial.transform import Rotation

from ramvo.errors import MetricsError
from ramvo.geometry import integrate, relative_poses
from ramvo.metrics import (
    KITTI_LENGTHS,
    ate,
    evaluate,
    kitti_odometry_error,
    rpe,
    summarize,
    trajectory_distances,
    umeyama,
)
from ramvo.trajectory import read_kitti


def straight_line(n_frames: int, step: float = 1.0, scale: float = 1.0) -> np.ndarray:
    """``[n, 4, 4]`` poses moving forward (z) by ``scale * step`` per frame."""
    T = np.tile(np.eye(4), (n_frames, 1, 1))
    T[:, 2, 3] = np.arange(n_frames) * step * scale
    return T


def Ry(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, a, 0.0]).as_matrix()


def random_walk(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rel = np.tile(np.eye(4), (n - 1, 1, 1))
    rel[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.02, size=(n - 1, 3))).as_matrix()
    rel[:, :3, 3] = np.array([0, 0, 1.0]) + rng.normal(scale=0.1, size=(n - 1, 3))
    return integrate(rel)


def pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


# ---------------------------------------------------------------- KITTI devkit, by hand


def test_distances() -> None:
    assert np.array_equal(trajectory_distances(straight_line(5, 2.0)), [0, 2, 4, 6, 8])


def test_straight_line_scale_error_gives_ten_percent() -> None:
    # 1000 m at 1 m/frame; the prediction travels 1.1 m per frame.
    gt = straight_line(1001)
    pred = straight_line(1001, scale=1.1)
    res = kitti_odometry_error(gt, pred)
    # A segment of length L starting at f ends at the first frame beyond f + L, i.e. f + L + 1,
    # so each segment covers L + 1 metres and its error is 0.1 (L + 1) / L.
    expected_t, expected_n = [], []
    for L in KITTI_LENGTHS:
        firsts = [f for f in range(0, 1001, 10) if f + L + 1 <= 1000]
        expected_n.append(len(firsts))
        expected_t += [0.1 * (L + 1) / L] * len(firsts)
    assert res.n_segments == sum(expected_n)
    assert res.t_rel == pytest.approx(100 * np.mean(expected_t), abs=1e-9)
    assert res.t_rel == pytest.approx(10.0, abs=0.11)
    assert res.r_rel == pytest.approx(0.0, abs=1e-9)
    assert [p.n_segments for p in res.per_length] == expected_n
    assert expected_n[0] == 90 and expected_n[-1] == 20
    for p in res.per_length:
        assert p.t_rel == pytest.approx(10.0 * (p.length + 1) / p.length, abs=1e-9)
        assert p.r_rel == pytest.approx(0.0, abs=1e-9)
    assert res.reason is None


def test_constant_yaw_drift_gives_known_r_rel() -> None:
    # The prediction turns about the vertical axis by kappa per metre of travel.
    kappa = math.radians(0.02)  # 2 deg / 100 m
    n = 1001
    gt = straight_line(n)
    rel = np.tile(pose(Ry(kappa), np.array([0, 0, 1.0])), (n - 1, 1, 1))
    pred = integrate(rel)
    res = kitti_odometry_error(gt, pred)
    for p in res.per_length:
        # rotation error over a segment of L + 1 frames, divided by L
        expected = math.degrees(kappa * (p.length + 1) / p.length) * 100
        assert p.r_rel == pytest.approx(expected, rel=1e-6)
    assert res.r_rel == pytest.approx(2.0, abs=0.03)
    assert res.t_rel > 0


def test_perfect_prediction_and_frame_step() -> None:
    gt = random_walk(400, seed=1)
    res = kitti_odometry_error(gt, gt.copy())
    assert res.t_rel == pytest.approx(0, abs=1e-9) and res.r_rel == pytest.approx(0, abs=1e-6)
    all_steps = kitti_odometry_error(gt, gt, step=1)
    assert all_steps.n_segments > 9 * res.n_segments
    assert set(np.unique(res.first_frame) % 10) == {0}


def test_short_trajectory_has_no_segment() -> None:
    gt = straight_line(51)
    res = kitti_odometry_error(gt, straight_line(51, scale=1.2))
    assert res.n_segments == 0 and res.t_rel is None and res.r_rel is None
    assert res.reason == "no 100 m segment: trajectory is only 50.0 m long; t_rel/r_rel undefined, see ATE and RPE"
    assert all(p.t_rel is None and p.n_segments == 0 for p in res.per_length)
    d = evaluate(gt, straight_line(51, scale=1.2)).to_dict()
    assert d["t_rel"] is None and d["r_rel"] is None and d["n_segments"] == 0
    assert "only 50.0 m" in d["note"]
    json.dumps(d, allow_nan=False)
    assert d["rpe_trans"] == pytest.approx(0.2)


def test_just_over_100_m_has_a_segment() -> None:
    res = kitti_odometry_error(straight_line(102), straight_line(102))
    assert res.n_segments == 1 and res.per_length[0].n_segments == 1


@needs_predictions
def test_first_160_frames_of_07() -> None:
    gt = read_kitti(KITTI_POSES / "07.txt")[:160]
    res = evaluate(gt, gt)
    assert res.kitti.n_segments == 0 and res.kitti.t_rel is None
    assert "trajectory is only 90.6 m long" in res.note


def test_kitti_argument_checks() -> None:
    gt = straight_line(20)
    with pytest.raises(MetricsError, match="20 poses but prediction has 19"):
        kitti_odometry_error(gt, gt[:19])
    with pytest.raises(MetricsError, match="step"):
        kitti_odometry_error(gt, gt, step=0)
    with pytest.raises(MetricsError, match="positive"):
        kitti_odometry_error(gt, gt, lengths=(0,))


def _devkit_loop(gt: np.ndarray, pred: np.ndarray) -> tuple[float, float, int]:
    """evaluate_odometry.cpp, written plainly, as a second check."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + float(np.linalg.norm(gt[i, :3, 3] - gt[i - 1, :3, 3])))
    errs = []
    for first in range(0, len(gt), 10):
        for L in KITTI_LENGTHS:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + L), -1)
            if last == -1:
                continue
            dg = np.linalg.inv(gt[first]) @ gt[last]
            dp = np.linalg.inv(pred[first]) @ pred[last]
            e = np.linalg.inv(dp) @ dg
            r = math.acos(max(min(0.5 * (e[0, 0] + e[1, 1] + e[2, 2] - 1.0), 1.0), -1.0))
            errs.append((r / L, float(np.linalg.norm(e[:3, 3])) / L))
    r_mean = float(np.mean([e[0] for e in errs]))
    t_mean = float(np.mean([e[1] for e in errs]))
    return t_mean * 100, math.degrees(r_mean) * 100, len(errs)


def test_matches_plain_devkit_loop_on_random_walk() -> None:
    gt = random_walk(700, seed=2)
    pred = random_walk(700, seed=3)
    t, r, n = _devkit_loop(gt, pred)
    res = kitti_odometry_error(gt, pred)
    assert res.n_segments == n
    assert res.t_rel == pytest.approx(t, rel=1e-10)
    assert res.r_rel == pytest.approx(r, rel=1e-10)


@needs_predictions
def test_matches_plain_devkit_loop_on_sequence_04() -> None:
    pred = read_kitti(PREDICTIONS / "04_ppo_1024.txt")
    gt = read_kitti(KITTI_POSES / "04.txt")[: len(pred)]
    t, r, n = _devkit_loop(gt, pred)
    res = kitti_odometry_error(gt, pred)
    assert res.n_segments == n
    assert res.t_rel == pytest.approx(t, rel=1e-10)
    assert res.r_rel == pytest.approx(r, rel=1e-10)


# ---------------------------------------------------------------- ATE


def test_umeyama_recovers_a_similarity() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(50, 3))
    R = Rotation.random(random_state=5).as_matrix()
    t = np.array([1.0, -2.0, 3.0])
    y = 2.5 * x @ R.T + t
    R2, t2, s2 = umeyama(x, y, with_scale=True)
    assert np.allclose(R2, R) and np.allclose(t2, t) and s2 == pytest.approx(2.5)
    R3, _, s3 = umeyama(x, x @ R.T)
    assert np.allclose(R3, R) and s3 == 1.0


def test_ate_hand_cases() -> None:
    gt = random_walk(200, seed=6)
    M = pose(Rotation.random(random_state=7).as_matrix(), np.array([10.0, -5.0, 2.0]))
    moved = M @ gt
    assert ate(gt, moved, "se3").rmse == pytest.approx(0, abs=1e-9)
    assert ate(gt, moved, "none").rmse > 1.0

    scaled = moved.copy()
    scaled[:, :3, 3] *= 2.0
    r = ate(gt, scaled, "sim3")
    assert r.rmse == pytest.approx(0, abs=1e-9) and r.scale == pytest.approx(0.5)
    assert ate(gt, scaled, "se3").rmse > 1.0

    shifted = gt.copy()
    shifted[:, :3, 3] += [3.0, 0.0, 4.0]
    r = ate(gt, shifted, "none")
    assert r.rmse == pytest.approx(5.0) and r.max == pytest.approx(5.0) and r.std == pytest.approx(0, abs=1e-12)
    assert r.n == 200 and r.scale == 1.0


def test_ate_straight_line_is_accepted_and_static_sim3_is_refused() -> None:
    gt = straight_line(100)
    assert ate(gt, straight_line(100, scale=1.1), "sim3").rmse == pytest.approx(0, abs=1e-9)
    assert ate(gt, straight_line(100, scale=1.1), "se3").rmse > 0
    with pytest.raises(MetricsError, match="prediction does not move"):
        ate(gt, straight_line(100, scale=0.0), "sim3")
    with pytest.raises(MetricsError, match="ground truth does not move"):
        ate(straight_line(100, scale=0.0), gt, "sim3")
    with pytest.raises(MetricsError, match="unknown alignment"):
        ate(gt, gt, "affine")


# ---------------------------------------------------------------- RPE


def test_rpe_constant_error_pose() -> None:
    gt = random_walk(300, seed=8)
    E = pose(Rotation.from_rotvec([0.0, math.radians(0.5), 0.0]).as_matrix(), np.array([0.03, 0.0, 0.04]))
    pred = integrate(relative_poses(gt) @ E)
    r = rpe(gt, pred)
    assert r.n == 299 and r.delta == 1
    assert r.trans_rmse == pytest.approx(0.05, rel=1e-9) and r.trans_mean == pytest.approx(0.05, rel=1e-9)
    assert r.rot_rmse == pytest.approx(0.5, rel=1e-9) and r.rot_mean == pytest.approx(0.5, rel=1e-9)
    with pytest.raises(MetricsError, match="delta"):
        rpe(gt, pred, delta=0)


# ---------------------------------------------------------------- evaluate


def test_evaluate_length_mismatch_and_truncate() -> None:
    gt = random_walk(120, seed=9)
    pred = gt[:100]
    with pytest.raises(MetricsError) as info:
        evaluate(gt, pred, gt_name="00.txt", pred_name="p.txt")
    msg = str(info.value)
    assert "120 poses" in msg and "has 100" in msg and "--truncate" in msg
    res = evaluate(gt, pred, truncate=True)
    d = res.to_dict()
    for key in ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot", "align", "n_poses", "per_length", "n_segments"):
        assert key in d
    assert d["n_poses"] == 100 and d["n_gt"] == 120 and d["truncated"] is True
    assert d["ate"] == pytest.approx(0, abs=1e-9)
    assert len(d["per_length"]) == 8


def test_summarize_skips_undefined() -> None:
    long = evaluate(straight_line(300), straight_line(300, scale=1.1))
    short = evaluate(straight_line(30), straight_line(30, scale=1.1))
    m = summarize([long, short])
    assert m["t_rel"] == pytest.approx(long.kitti.t_rel) and m["n_pairs_with_segments"] == 1
    assert m["ate"] == pytest.approx((long.ate.rmse + short.ate.rmse) / 2)


# ---------------------------------------------------------------- evo as oracle

EVO_CASES = ["04_ppo_256", "06_reinforce", "09_ppo_1024", "00_ppo_1024"]


@needs_predictions
@pytest.mark.parametrize("name", EVO_CASES)
def test_ate_rpe_equal_evo(name: str) -> None:
    evo_metrics = pytest.importorskip("evo.core.metrics")
    from evo.core.trajectory import PosePath3D

    pred = read_kitti(PREDICTIONS / f"{name}.txt")
    gt_full = read_kitti(KITTI_POSES / f"{name[:2]}.txt")
    res = evaluate(gt_full, pred, align="se3", truncate=True)
    gt = gt_full[: len(pred)]
    ref = PosePath3D(poses_se3=list(gt))
    est = PosePath3D(poses_se3=list(pred))
    stat = evo_metrics.StatisticsType

    for align in ("se3", "sim3"):
        e = copy.deepcopy(est)
        e.align(ref, correct_scale=align == "sim3")
        m = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
        m.process_data((ref, e))
        ours = ate(gt, pred, align)
        assert ours.rmse == pytest.approx(m.get_statistic(stat.rmse), abs=1e-6)
        assert ours.mean == pytest.approx(m.get_statistic(stat.mean), abs=1e-6)
        assert ours.median == pytest.approx(m.get_statistic(stat.median), abs=1e-6)
        assert ours.std == pytest.approx(m.get_statistic(stat.std), abs=1e-6)
        assert ours.max == pytest.approx(m.get_statistic(stat.max), abs=1e-6)
    assert res.ate.rmse == pytest.approx(ate(gt, pred, "se3").rmse, abs=1e-12)

    unit = evo_metrics.Unit.frames
    mt = evo_metrics.RPE(evo_metrics.PoseRelation.translation_part, delta=1, delta_unit=unit, all_pairs=False)
    mt.process_data((ref, est))
    mr = evo_metrics.RPE(evo_metrics.PoseRelation.rotation_angle_deg, delta=1, delta_unit=unit, all_pairs=False)
    mr.process_data((ref, est))
    assert res.rpe.trans_rmse == pytest.approx(mt.get_statistic(stat.rmse), abs=1e-6)
    assert res.rpe.trans_mean == pytest.approx(mt.get_statistic(stat.mean), abs=1e-6)
    assert res.rpe.rot_rmse == pytest.approx(mr.get_statistic(stat.rmse), abs=1e-6)
    assert res.rpe.rot_mean == pytest.approx(mr.get_statistic(stat.mean), abs=1e-6)


def test_sigma_coverage_of_a_calibrated_and_an_overconfident_gaussian() -> None:
    from ramvo.metrics import GAUSSIAN_COVERAGE, sigma_coverage

    rng = np.random.default_rng(0)
    target = rng.normal(size=(20000, 6))
    sigma = np.tile([0.01, 0.02, 0.01, 0.1, 0.05, 0.5], (20000, 1))
    pred = target + rng.normal(size=target.shape) * sigma  # errors drawn from the predicted Gaussian
    assert sigma_coverage(pred, sigma, target, 1.0) == pytest.approx(GAUSSIAN_COVERAGE[1], abs=0.8)
    assert sigma_coverage(pred, sigma, target, 2.0) == pytest.approx(GAUSSIAN_COVERAGE[2], abs=0.5)
    assert sigma_coverage(pred, sigma / 4, target, 1.0) < 30  # a quarter of the std: over-confident
    assert sigma_coverage(target, sigma, target) == 100.0
    with pytest.raises(ValueError, match="same"):
        sigma_coverage(pred[:, :3], sigma, target)
    with pytest.raises(ValueError, match="positive"):
        sigma_coverage(pred, -sigma, target)
