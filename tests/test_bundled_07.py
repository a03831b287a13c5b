"""The bundled weights on KITTI 07 (frames 0-159) through the default prediction path, pinned.

The figures are those the README reports (the drive validated the checkpoint: validation
figures). A change to the prediction path (decoding, the calibration read beside the frames,
resampling, preprocessing, the model, its sampled rollout, integration) that moves them
fails here. The epipolar engine is pinned more loosely: OpenCV's tracking may differ in its
last bits from one CPU to another.
"""

from __future__ import annotations

import pytest
from conftest import KITTI

from ramvo.metrics import evaluate
from ramvo.pipeline import PredictOptions, run_predict
from ramvo.trajectory import read_kitti

SEQ = KITTI / "sequences" / "07"

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (SEQ / "image_0").is_dir(), reason="shared KITTI 07 frames not available")]

#: (ATE m, RPE m, RPE deg) of `ramvo predict --checkpoint kitti-subset --images .../07/image_0`
LEARNED = (2.0466, 0.13904, 0.28697)
EPIPOLAR = (2.2536, 0.13814, 0.04245)
GROUND = (1.3963, 0.06642, 0.04245)  # ... --geometry epipolar --scale ground


def _figures(tmp_path, geometry: str, scale: str = "pair") -> tuple[float, float, float]:
    summary = run_predict(PredictOptions(checkpoint="kitti-subset", images=str(SEQ / "image_0"),
                                         out=str(tmp_path / f"{geometry}.txt"), geometry=geometry, scale=scale,
                                         progress=False))
    assert any("beside the frames" in note for note in summary.notes)  # 07's own calib.txt
    res = evaluate(read_kitti(KITTI / "poses" / "07.txt"), read_kitti(tmp_path / f"{geometry}.txt"))
    return res.ate.rmse, res.rpe.trans_rmse, res.rpe.rot_rmse


def test_the_default_prediction_of_07_is_pinned(tmp_path):
    ate, rpe_t, rpe_r = _figures(tmp_path, "learned")
    assert ate == pytest.approx(LEARNED[0], abs=1e-3)
    assert rpe_t == pytest.approx(LEARNED[1], abs=1e-3) and rpe_r == pytest.approx(LEARNED[2], abs=1e-3)


def test_the_epipolar_prediction_of_07_is_pinned(tmp_path):
    ate, rpe_t, rpe_r = _figures(tmp_path, "epipolar")
    assert ate == pytest.approx(EPIPOLAR[0], abs=2e-2)
    assert rpe_t == pytest.approx(EPIPOLAR[1], abs=2e-3) and rpe_r == pytest.approx(EPIPOLAR[2], abs=5e-3)


def test_the_ground_plane_prediction_of_07_is_pinned(tmp_path):
    ate, rpe_t, rpe_r = _figures(tmp_path, "epipolar", "ground")
    assert ate == pytest.approx(GROUND[0], abs=2e-2)
    assert rpe_t == pytest.approx(GROUND[1], abs=2e-3) and rpe_r == pytest.approx(GROUND[2], abs=5e-3)
