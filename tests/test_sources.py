"""Frame sources, the writers beside the trajectory, and the prefetching thread."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from conftest import make_kitti
from ramvo.errors import PredictError
from ramvo.outputs import tum_stamps, write_pairs
from ramvo.prefetch import prefetch
from ramvo.sources import image_size, open_frames


def test_a_kitti_folder_brings_its_calibration_and_times(tmp_path):
    root = make_kitti(tmp_path, n=5, size=(124, 38), ext=".webp")
    for folder in (root / "sequences" / "00", root / "sequences" / "00" / "image_0"):
        src = open_frames(images=folder)
        assert src.kind == "images" and src.size == (124, 38) and src.total == 5
        assert src.calib_path == root / "sequences" / "00" / "calib.txt"
        assert src.times is not None and np.allclose(src.times, np.arange(5) / 10)
        assert src.fps == pytest.approx(10.0)
        assert list(src) == src.files and src.decoded == 5


def test_a_plain_folder_has_neither(tmp_path):
    root = make_kitti(tmp_path, n=3, calib=False, times=False)
    src = open_frames(images=root / "sequences" / "00" / "image_0")
    assert src.calib_path is None and src.times is None and src.fps is None


def test_mixed_sizes_are_found_from_the_headers(tmp_path):
    root = make_kitti(tmp_path, n=4, size=(124, 38))
    bad = root / "sequences" / "00" / "image_0" / "000003.png"
    cv2.imwrite(str(bad), np.zeros((20, 60), np.uint8))
    assert image_size(bad) == (60, 20)
    with pytest.raises(PredictError, match=r"000003.png is 60x20 but the first frame 000000.png is 124x38"):
        open_frames(images=root / "sequences" / "00")
    assert open_frames(images=root / "sequences" / "00", check_sizes=False).size == (124, 38)


def test_a_video_source_counts_what_it_decoded(tmp_path):
    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (64, 48))
    for i in range(6):
        writer.write(np.full((48, 64, 3), 20 * i, np.uint8))
    writer.release()
    src = open_frames(video=path)
    assert src.kind == "video" and src.size == (64, 48) and src.fps == pytest.approx(25.0) and src.total == 6
    frames = list(src)
    assert len(frames) == 6 and frames[0].shape == (48, 64) and src.decoded == 6 and not src.short
    with pytest.raises(PredictError, match="exactly one"):
        open_frames(images=tmp_path, video=path)


def test_tum_stamps_come_from_the_frames_times_or_the_rate():
    times = np.array([0.0, 0.103632, 0.207264, 0.310896])
    assert tum_stamps(np.array([0, 2]), times, 9.6).tolist() == [0.0, 0.207264]
    stamps = tum_stamps(np.arange(4), None, 9.6495)
    assert stamps.tolist() == [0.0, 0.103632, 0.207265, 0.310897]  # to the microsecond, no float noise
    assert repr(float(stamps[1])) == "0.103632"


def test_write_pairs(tmp_path):
    write_pairs(tmp_path / "p.csv", {"geometric": [1, 0], "step_m": [0.5, 1.25]})
    assert (tmp_path / "p.csv").read_text() == "pair,geometric,step_m\n0,1,0.5\n1,0,1.25\n"


def test_prefetch_keeps_order_and_raises_where_it_failed():
    assert list(prefetch(range(50), lambda x: x * x, depth=4)) == [x * x for x in range(50)]
    assert list(prefetch(range(5), lambda x: -x, depth=0)) == [0, -1, -2, -3, -4]

    def fail_at_3(x: int) -> int:
        if x == 3:
            raise ValueError("bad frame 3")
        return x

    got = []
    with pytest.raises(ValueError, match="bad frame 3"):
        for v in prefetch(range(10), fail_at_3, depth=2):
            got.append(v)
    assert got == [0, 1, 2]


def test_prefetch_thread_ends_with_its_consumer():
    before = threading.active_count()
    seen = []

    def slow(x: int) -> int:
        seen.append(x)
        time.sleep(0.01)
        return x

    gen = prefetch(range(1000), slow, depth=3)
    assert next(gen) == 0
    gen.close()
    assert threading.active_count() == before
    assert len(seen) < 10  # it stopped working ahead


def test_auto_engine_takes_onnx_for_long_sequences_on_the_cpu():
    from ramvo.pipeline import AUTO_ONNX_FRAMES, choose_engine

    assert choose_engine("auto", "cpu", 160) == "torch"
    assert choose_engine("auto", "cpu", AUTO_ONNX_FRAMES + 1) == "onnx"
    assert choose_engine("auto", "cpu", None) == "onnx"  # a video that does not say: likely long
    assert choose_engine("auto", "cuda", 5000) == "torch"
    assert choose_engine("torch", "cpu", 5000) == "torch" and choose_engine("onnx", "cpu", 10) == "onnx"
