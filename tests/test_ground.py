"""The ground-plane scale: the road seen at the camera's known height gives the step in metres."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import KITTI

from ramvo.baselines.classical import ClassicalVO, MotionEstimate, estimate_motion, gt_step_lengths
from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import to_gray
from ramvo.epipolar import TRACKING
from ramvo.errors import PredictError
from ramvo.geometry import vector_to_pose
from ramvo.ground import GroundScale, GroundSettings, _triangulate, plane_height, road_region

K = np.array([[718.856, 0.0, 607.19], [0.0, 718.856, 185.22], [0.0, 0.0, 1.0]])


def _road(rng: np.random.Generator, n: int, height: float, pitch_deg: float = 0.0) -> np.ndarray:
    """``n`` points of a road ``height`` below the camera, 5-30 m ahead, tilted by ``pitch_deg``."""
    pts = np.c_[rng.uniform(-4, 4, n), np.full(n, height), rng.uniform(5, 30, n)]
    c, s = np.cos(np.radians(pitch_deg)), np.sin(np.radians(pitch_deg))
    return pts @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T


def test_plane_height_finds_the_level_plane_among_outliers():
    rng = np.random.default_rng(1)
    road = _road(rng, 120, 1.65, pitch_deg=3.0)
    wall = np.c_[np.full(60, 3.0), rng.uniform(-3, 0, 60), rng.uniform(5, 20, 60)]  # a wall beside the road
    height, inliers = plane_height(np.r_[road, wall], GroundSettings())
    assert height == pytest.approx(1.65, rel=1e-9) and inliers == 120
    assert plane_height(wall, GroundSettings()) == (None, 0)  # no level plane: the wall is upright
    assert plane_height(road[:5], GroundSettings()) == (None, 0)  # too few points


def test_triangulated_road_gives_the_step_in_metres():
    """Road points seen by two cameras a known step apart: triangulated with the unit direction,
    the plane's distance is height / step, so camera height over it is the step (to 1e-6)."""
    rng = np.random.default_rng(2)
    road = _road(rng, 200, 1.65)
    rel = vector_to_pose(np.array([0.002, 0.01, -0.02, 0.05, 0.01, 1.3]))  # frame t+1 in frame t
    R, t = rel[:3, :3], rel[:3, 3]

    def project(X: np.ndarray) -> np.ndarray:
        x = X @ K.T
        return x[:, :2] / x[:, 2:]

    p0, p1 = project(road), project((road - t) @ R)
    points = _triangulate(p0, p1, K, R, t / np.linalg.norm(t))
    height, _ = plane_height(points, GroundSettings())
    assert len(points) == 200
    assert GroundSettings().camera_height / height == pytest.approx(np.linalg.norm(t), rel=1e-6)


def test_road_region_lies_below_the_horizon():
    mask = road_region(K, (1241, 376))
    top = 185.22 + 718.856 * np.tan(np.radians(2.0))
    rows = np.flatnonzero(mask.any(axis=1))
    assert abs(rows[0] - top) <= 1 and rows[-1] == 375
    assert mask[375, 0] and mask[375, 1240] and not mask[int(top) + 2, 0]
    assert not road_region(K, (1241, 190)).any()  # a frame cut at the horizon has no road


def test_bad_settings_are_refused():
    with pytest.raises(PredictError, match="camera height"):
        GroundSettings(camera_height=0.0)
    with pytest.raises(PredictError, match="inlier_fraction"):
        GroundSettings(inlier_fraction=1.5)


def test_failed_geometry_has_no_ground_scale():
    g = GroundScale(ClassicalVO(K))
    img = np.zeros((376, 1241), dtype=np.uint8)
    est = g.estimate(img, img, MotionEstimate(None, None, 3, 0, "tracks"))
    assert not est.ok and est.reason == "geometry" and g.step(est) is None


@pytest.mark.skipif(not (KITTI / "sequences" / "07" / "image_0").is_dir(), reason="shared KITTI 07 not available")
def test_real_road_reads_the_true_step_length():
    """On 40 pairs of KITTI 07 (frames 40-80, the car speeding up from 0.46 to 0.85 m a frame), the road plane at 1.65 m gives
    each pair's step within a few per cent of the truth in the median."""
    seq = read_sequence(KITTI, "07")
    vo = ClassicalVO(seq.P0, TRACKING)
    ground = GroundScale(vo)
    truth = gt_step_lengths(seq.poses[40:81])
    steps = []
    prev = to_gray(seq.frames[40])
    for frame in seq.frames[41:81]:
        img = to_gray(frame)
        p0, p1 = vo.track(prev, img)
        steps.append(ground.step(ground.estimate(prev, img, estimate_motion(p0, p1, vo.K, TRACKING))))
        prev = img
    found = np.array([s is not None for s in steps])
    ratio = np.array([s for s in steps if s is not None]) / truth[found]
    assert found.sum() >= 36
    assert abs(np.median(ratio) - 1) < 0.05 and np.median(np.abs(ratio - 1)) < 0.08


def test_road_corners_are_those_of_the_whole_frame_under_the_mask():
    """The tracker searches only the rows the mask covers: the corners are the same."""
    import cv2

    from ramvo.baselines.classical import _detect
    from ramvo.ground import ROAD_TRACKING

    rng = np.random.default_rng(4)
    img = cv2.GaussianBlur((rng.random((376, 1241)) * 255).astype(np.uint8), (5, 5), 1.5)
    mask = road_region(K, (1241, 376))
    st = ROAD_TRACKING
    whole = cv2.goodFeaturesToTrack(img, st.max_corners, st.quality, st.min_distance, mask=mask,
                                    blockSize=st.block_size)
    assert np.array_equal(_detect(img, st, mask), whole) and len(whole) == st.max_corners
    assert _detect(img, st, np.zeros_like(mask)) is None
