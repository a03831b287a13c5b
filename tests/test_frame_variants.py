"""scripts/frame_variants.py: copies of a drive with its frames changed, in the KITTI layout."""

from __future__ import annotations

import numpy as np

from ramvo.data.kitti import read_sequence
from ramvo.data.preprocess import load_gray

from conftest import load_script


def test_a_variant_is_the_drive_cut_and_changed(tiny_data, tmp_path):
    fv = load_script("frame_variants")
    orig = read_sequence(tiny_data, "02")
    same = read_sequence(fv.write_variant(tiny_data, "02", tmp_path / "same", "same", frames=5), "02")
    low = read_sequence(fv.write_variant(tiny_data, "02", tmp_path / "contrast", "contrast", frames=5), "02")
    for seq in (same, low):
        assert len(seq.frames) == 5 and seq.poses is not None and len(seq.poses) == 5
        np.testing.assert_allclose(seq.poses, orig.poses[:5], atol=1e-8)
        np.testing.assert_allclose(seq.P0, orig.P0)
    for i in range(5):
        a = load_gray(orig.frames[i]).astype(np.float64)
        assert np.array_equal(load_gray(same.frames[i]), load_gray(orig.frames[i]))
        b = load_gray(low.frames[i]).astype(np.float64)
        assert abs(b.std() - 0.5 * a.std()) < 1.0  # the contrast halved
    assert len(read_sequence(fv.write_variant(tiny_data, "02", tmp_path / "all", "blur"), "02").frames) == len(orig.frames)
