"""The KITTI-layout reader: real data, malformed folders, and the same errors via ``ramvo prepare``."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import (
    KITTI,
    KITTI_POSES,
    make_kitti,
    needs_kitti,
    needs_poses,
    refused,
    run_cli,
    synthetic_poses,
    truncate,
)

from ramvo.data.kitti import (
    DEFAULT_RATE_HZ,
    list_sequences,
    read_image_folder,
    read_sequence,
)
from ramvo.errors import DataError
from ramvo.trajectory import write_kitti

# ---------------------------------------------------------------- real data


@needs_kitti
def test_real_subset_sequences() -> None:
    assert list_sequences(KITTI) == ["00", "02", "05", "07"]
    seq = read_sequence(KITTI, "00")
    assert len(seq) == 300 and seq.frames[0].name == "000000.webp" and seq.frames[-1].name == "000299.webp"
    assert seq.P0.shape == (3, 4) and seq.P0[0, 2] == pytest.approx(607.1928)
    assert seq.poses is not None and seq.poses.shape == (300, 4, 4)
    assert seq.times.shape == (300,) and seq.times[1] == pytest.approx(0.1037359)
    seq07 = read_sequence(KITTI, "07")
    assert len(seq07) == 160 and seq07.poses is not None and seq07.poses.shape == (160, 4, 4)


@needs_kitti
@needs_poses
def test_real_subset_poses_are_the_head_of_the_full_ground_truth() -> None:
    from ramvo.trajectory import read_kitti

    for name in ("00", "02", "05", "07"):
        seq = read_sequence(KITTI, name)
        full = read_kitti(KITTI_POSES / f"{name}.txt")
        np.testing.assert_array_equal(seq.poses, full[: len(seq)])


@needs_kitti
def test_missing_times_means_10_hz() -> None:
    missing = [n for n in list_sequences(KITTI) if not (KITTI / "sequences" / n / "times.txt").exists()]
    assert missing, "the shared subset has sequences without times.txt"
    seq = read_sequence(KITTI, missing[0])
    np.testing.assert_allclose(seq.times, np.arange(len(seq)) / DEFAULT_RATE_HZ)


# ---------------------------------------------------------------- malformed folders


def test_synthetic_sequence_and_mixed_extensions(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=4)
    img = cv2.imread(str(tmp_path / "sequences/00/image_0/000002.png"))
    (tmp_path / "sequences/00/image_0/000002.png").unlink()
    cv2.imwrite(str(tmp_path / "sequences/00/image_0/000002.jpg"), img)
    (tmp_path / "sequences/00/image_0/notes.txt").write_text("ignored")
    seq = read_sequence(tmp_path, "00")
    assert [p.name for p in seq.frames] == ["000000.png", "000001.png", "000002.jpg", "000003.png"]
    assert seq.poses is not None and seq.poses.shape == (4, 4, 4)


def test_sequence_without_poses(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=3, poses=False, times=False)
    seq = read_sequence(tmp_path, "00")
    assert seq.poses is None and seq.times.tolist() == [0.0, 0.1, 0.2]


def test_missing_calib_names_the_path(tmp_path: Path) -> None:
    make_kitti(tmp_path, calib=False)
    with pytest.raises(DataError, match="calib.txt") as exc:
        read_sequence(tmp_path, "00")
    assert str(tmp_path / "sequences" / "00" / "calib.txt") in str(exc.value)


def test_calib_without_p0(tmp_path: Path) -> None:
    make_kitti(tmp_path)
    (tmp_path / "sequences/00/calib.txt").write_text("P1: 1 2 3\n")
    with pytest.raises(DataError, match="no 'P0:' line"):
        read_sequence(tmp_path, "00")


def test_pose_count_mismatch_names_both_counts_and_paths(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=5)
    write_kitti(tmp_path / "poses" / "00.txt", synthetic_poses(7))
    with pytest.raises(DataError) as exc:
        read_sequence(tmp_path, "00")
    msg = str(exc.value)
    assert "5 frames" in msg and "7 poses" in msg
    assert str(tmp_path / "sequences" / "00" / "image_0") in msg and str(tmp_path / "poses" / "00.txt") in msg


def test_times_count_mismatch(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=5)
    (tmp_path / "sequences/00/times.txt").write_text("0\n0.1\n")
    with pytest.raises(DataError, match=r"5 frames .* but 2 timestamps"):
        read_sequence(tmp_path, "00")


def test_gap_names_the_first_missing_number(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=6, poses=False)
    (tmp_path / "sequences/00/image_0/000003.png").unlink()
    (tmp_path / "sequences/00/image_0/000004.png").unlink()
    with pytest.raises(DataError, match="frame 000003 is missing"):
        read_sequence(tmp_path, "00")


def test_numbering_must_start_at_zero(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=3, poses=False, times=False)
    (tmp_path / "sequences/00/image_0/000000.png").unlink()
    with pytest.raises(DataError, match="frame 000000 is missing"):
        read_sequence(tmp_path, "00")


def test_duplicate_frame_number(tmp_path: Path) -> None:
    make_kitti(tmp_path, n=3)
    img = cv2.imread(str(tmp_path / "sequences/00/image_0/000001.png"))
    cv2.imwrite(str(tmp_path / "sequences/00/image_0/000001.jpg"), img)
    with pytest.raises(DataError, match="appears twice"):
        read_sequence(tmp_path, "00")


def test_empty_image_folder(tmp_path: Path) -> None:
    (tmp_path / "sequences/00/image_0").mkdir(parents=True)
    with pytest.raises(DataError, match="holds no frames"):
        read_sequence(tmp_path, "00")


def test_unknown_sequence_lists_available(tmp_path: Path) -> None:
    make_kitti(tmp_path, "00")
    make_kitti(tmp_path, "01")
    with pytest.raises(DataError, match=r"'05' not found .*available: 00, 01"):
        read_sequence(tmp_path, "05")


def test_missing_root_and_layout(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="does not exist"):
        read_sequence(tmp_path / "nope", "00")
    with pytest.raises(DataError, match="no 'sequences' folder.*image_0"):
        list_sequences(tmp_path)


def test_read_image_folder_sorts_naturally(tmp_path: Path) -> None:
    img = np.zeros((4, 4), np.uint8)
    for name in ("frame10.png", "frame2.jpg", "frame1.bmp", "frame0.webp", "readme.txt"):
        if name.endswith(".txt"):
            (tmp_path / name).write_text("x")
        else:
            assert cv2.imwrite(str(tmp_path / name), img)
    assert [p.name for p in read_image_folder(tmp_path)] == ["frame0.webp", "frame1.bmp", "frame2.jpg", "frame10.png"]


def test_read_image_folder_errors(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="holds no images"):
        read_image_folder(tmp_path)
    with pytest.raises(DataError, match="does not exist"):
        read_image_folder(tmp_path / "missing")


def test_read_image_folder_refuses_broken_links_and_ambiguous_order(tmp_path: Path) -> None:
    img = np.zeros((4, 4), np.uint8)
    for name in ("000000.png", "000001.png"):
        assert cv2.imwrite(str(tmp_path / name), img)
    (tmp_path / "000002.png").symlink_to(tmp_path / "gone.png")
    with pytest.raises(DataError, match="000002.png is a link to a file that does not exist"):
        read_image_folder(tmp_path)
    (tmp_path / "000002.png").unlink()
    assert cv2.imwrite(str(tmp_path / "000001.webp"), img)  # the same number twice
    with pytest.raises(DataError, match="000001.png and 000001.webp .* ambiguous"):
        read_image_folder(tmp_path)


# ---------------------------------------------------------------- the same errors via `ramvo prepare`


def test_cli_missing_root(tmp_path: Path) -> None:
    proc = run_cli("prepare", "--data", str(tmp_path / "nope"), "--cache", str(tmp_path / "c"))
    refused(proc, "prepare", "does not exist")


def test_cli_no_sequences_folder(tmp_path: Path) -> None:
    proc = run_cli("prepare", "--data", str(tmp_path), "--cache", str(tmp_path / "c"))
    refused(proc, "prepare", "no 'sequences' folder", "sequences/XX/image_0")


def test_cli_unknown_sequence(tmp_path: Path) -> None:
    make_kitti(tmp_path / "d", "00")
    make_kitti(tmp_path / "d", "01")
    proc = run_cli("prepare", "--data", str(tmp_path / "d"), "--sequences", "00", "09", "--cache", str(tmp_path / "c"))
    refused(proc, "prepare", "09", "available: 00, 01")


def test_cli_reader_errors(tmp_path: Path) -> None:
    cases = {}
    make_kitti(tmp_path / "calib", calib=False)
    cases["calib"] = ("calib.txt",)
    make_kitti(tmp_path / "count", n=4)
    write_kitti(tmp_path / "count" / "poses" / "00.txt", synthetic_poses(6))
    cases["count"] = ("4 frames", "6 poses", str(tmp_path / "count" / "poses" / "00.txt"))
    make_kitti(tmp_path / "gap", n=4, poses=False, times=False)
    (tmp_path / "gap/sequences/00/image_0/000001.png").unlink()
    cases["gap"] = ("frame 000001 is missing",)
    (tmp_path / "empty/sequences/00/image_0").mkdir(parents=True)
    cases["empty"] = ("holds no frames",)
    for case, needles in cases.items():
        proc = run_cli("prepare", "--data", str(tmp_path / case), "--cache", str(tmp_path / "c"), "--workers", "1")
        refused(proc, "prepare", *needles)


def test_cli_corrupt_frame(tmp_path: Path) -> None:
    make_kitti(tmp_path / "d", n=5)
    bad = tmp_path / "d/sequences/00/image_0/000003.png"
    truncate(bad)
    proc = run_cli("prepare", "--data", str(tmp_path / "d"), "--cache", str(tmp_path / "c"), "--no-progress")
    refused(proc, "prepare", f"cannot decode frame {bad}", "corrupt, truncated")
