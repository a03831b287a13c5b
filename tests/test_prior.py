"""The planar motion prior: roll and pitch of RAM-VO's pairs set to zero, the rest kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ramvo.errors import PredictError
from ramvo.pipeline import PredictOptions, run_predict
from ramvo.predict import Odometry
from ramvo.prior import apply_prior
from ramvo.trajectory import read_kitti


def test_apply_prior_zeroes_roll_and_pitch_only():
    v = np.arange(1.0, 13.0).reshape(2, 6)
    planar = apply_prior(v, "planar")
    np.testing.assert_array_equal(planar[:, :2], 0.0)
    np.testing.assert_array_equal(planar[:, 2:], v[:, 2:])
    assert v[0, 0] == 1.0  # the input is not changed
    np.testing.assert_array_equal(apply_prior(v, "none"), v)
    with pytest.raises(PredictError, match="planar"):
        apply_prior(v, "flat")


def test_the_planar_prediction_keeps_yaw_and_translation(tiny_run: Path, tiny_data: Path, tmp_path: Path):
    ckpt = tiny_run / "checkpoints" / "last.pt"
    frames = sorted((tiny_data / "sequences" / "02" / "image_0").glob("*.png"))
    vo = Odometry.from_checkpoint(ckpt)
    plain = vo.predict(frames)
    vo.prior = "planar"
    planar = vo.predict(frames)
    assert np.abs(plain.relative[:, :2]).max() > 0  # the model reads some roll and pitch
    np.testing.assert_array_equal(planar.relative[:, :2], 0.0)
    np.testing.assert_allclose(planar.relative[:, 2:], plain.relative[:, 2:], rtol=0, atol=1e-12)
    with pytest.raises(PredictError, match="none, planar"):
        vo.prior = "level"
    # the pipeline (the CLI's path) says it and writes the planar trajectory
    out = tmp_path / "t.txt"
    summary = run_predict(PredictOptions(checkpoint=str(ckpt), images=str(frames[0].parent), out=str(out),
                                         prior="planar", engine="torch", progress=False))
    assert any("motion prior planar" in n for n in summary.notes)
    np.testing.assert_allclose(read_kitti(out), planar.poses, atol=1e-6)
    with pytest.raises(PredictError, match="motion prior"):
        run_predict(PredictOptions(checkpoint=str(ckpt), images=str(frames[0].parent), out=str(tmp_path / "u.txt"),
                                   prior="flat", progress=False))
    assert not (tmp_path / "u.txt").exists()
