"""Tests of ramvo.trajectory: KITTI/TUM reading, writing and refusals."""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import KITTI_POSES, PREDICTIONS, needs_predictions
from scipy.spatial.transform import Rotation

from ramvo.errors import TrajectoryError
from ramvo.trajectory import (
    Trajectory,
    load_trajectory,
    read_kitti,
    read_tum,
    save_trajectory,
    write_kitti,
    write_tum,
)

IDENTITY_LINE = "1 0 0 0 0 1 0 0 0 0 1 0\n"


def poses(n: int = 7, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.normal(scale=50, size=(n, 3))
    return T


# ---------------------------------------------------------------- round trips


def test_kitti_round_trip_stringio_is_exact() -> None:
    T = poses()
    buf = io.StringIO()
    write_kitti(buf, T)
    text = buf.getvalue()
    assert len(text.splitlines()) == 7
    assert all(len(line.split()) == 12 for line in text.splitlines())
    assert np.array_equal(read_kitti(io.StringIO(text)), T)


def test_tum_round_trip_stringio() -> None:
    T = poses()
    t = np.linspace(0.0, 0.6, 7) + 1.3e9
    buf = io.StringIO()
    write_tum(buf, t, T)
    t2, T2 = read_tum(io.StringIO(buf.getvalue()))
    assert np.array_equal(t2, t)
    assert np.allclose(T2, T, atol=1e-12)


def test_row_major_layout() -> None:
    line = "1 0 0 5 0 1 0 6 0 0 1 7\n"
    T = read_kitti(io.StringIO(line))
    assert T.shape == (1, 4, 4)
    assert np.allclose(T[0, :3, 3], [5, 6, 7])
    assert np.array_equal(T[0, 3], [0, 0, 0, 1])


def test_tum_column_order() -> None:
    s = np.sin(np.pi / 4)
    t, T = read_tum(io.StringIO(f"0.5 1 2 3 0 0 {s} {s}\n"))
    assert t.tolist() == [0.5]
    assert np.allclose(T[0, :3, 3], [1, 2, 3])
    assert np.allclose(T[0, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_comments_blank_lines_bom_and_commas_are_accepted(tmp_path: Path) -> None:
    f = tmp_path / "t.txt"
    f.write_bytes(("\ufeff# header\n\n" + IDENTITY_LINE + "   \n# c\n" + IDENTITY_LINE.replace(" ", ", ")).encode())
    assert read_kitti(f).shape == (2, 4, 4)
    assert read_kitti(str(f)).shape == (2, 4, 4)
    with open(f, encoding="utf-8") as fh:
        assert read_kitti(fh).shape == (2, 4, 4)


def test_paths_are_written_atomically_and_reread(tmp_path: Path) -> None:
    T = poses()
    f = tmp_path / "p.txt"
    write_kitti(f, T)
    assert np.array_equal(read_kitti(f), T)
    assert [p.name for p in tmp_path.iterdir()] == ["p.txt"]


def test_failed_write_keeps_previous_file(tmp_path: Path) -> None:
    f = tmp_path / "p.txt"
    f.write_text(IDENTITY_LINE)
    bad = poses()
    bad[3, 0, 0] = np.nan
    with pytest.raises(TrajectoryError, match="pose 3"):
        write_kitti(f, bad)
    assert f.read_text() == IDENTITY_LINE


def test_load_and_save_trajectory(tmp_path: Path) -> None:
    T = poses()
    save_trajectory(tmp_path / "a.txt", T)
    tr = load_trajectory(tmp_path / "a.txt")
    assert isinstance(tr, Trajectory) and len(tr) == 7 and tr.timestamps is None
    assert tr.path == str(tmp_path / "a.txt")
    assert np.array_equal(tr.positions, T[:, :3, 3])
    save_trajectory(tmp_path / "b.tum", tr, format="tum")
    tb = load_trajectory(tmp_path / "b.tum", format="tum")
    assert np.array_equal(tb.timestamps, np.arange(7.0))
    assert np.allclose(tb.poses, T, atol=1e-12)
    save_trajectory(tmp_path / "c.tum", Trajectory(T, np.arange(7) * 0.1), format="tum")
    assert np.allclose(load_trajectory(tmp_path / "c.tum", "tum").timestamps, np.arange(7) * 0.1)
    with pytest.raises(TrajectoryError, match="unknown trajectory format 'csv'"):
        load_trajectory(tmp_path / "a.txt", format="csv")


def test_write_refuses_bad_poses() -> None:
    with pytest.raises(TrajectoryError, match=r"\[N, 4, 4\]"):
        write_kitti(io.StringIO(), np.eye(4))
    with pytest.raises(TrajectoryError, match="no poses"):
        write_kitti(io.StringIO(), np.zeros((0, 4, 4)))
    T = poses()
    T[1, :3, :3] *= 2
    with pytest.raises(TrajectoryError, match="pose 1 .*not a rotation"):
        write_kitti(io.StringIO(), T)
    with pytest.raises(TrajectoryError, match="6 timestamps for 7 poses"):
        write_tum(io.StringIO(), np.zeros(6), poses())


# ---------------------------------------------------------------- refusals


def _kitti_error(text: str) -> str:
    with pytest.raises(TrajectoryError) as info:
        read_kitti(io.StringIO(text))
    return str(info.value)


def test_wrong_column_count_names_line_and_suggests_tum() -> None:
    msg = _kitti_error(IDENTITY_LINE + "# x\n" + "1 0 0 0 0 1 0 0 0 0 1\n")
    assert "line 3" in msg
    assert "has 11 numbers, a KITTI pose line needs 12 (row-major 3x4)" in msg
    assert "--format tum" in msg


def test_tum_with_kitti_file_suggests_kitti() -> None:
    with pytest.raises(TrajectoryError, match="has 12 numbers, a TUM line needs 8.*--format kitti"):
        read_tum(io.StringIO(IDENTITY_LINE))


@pytest.mark.parametrize(
    "text, pattern",
    [
        (IDENTITY_LINE + "1 0 0 0 0 1 0 zero 0 0 1 0\n", r"line 2: 'zero' is not a number"),
        (IDENTITY_LINE + "1 0 0 nan 0 1 0 0 0 0 1 0\n", r"line 2: value 4 is nan"),
        ("1 0 0 0 0 1 0 0 0 0 1 inf\n", r"line 1: value 12 is inf"),
        ("", "no pose line"),
        ("# only a comment\n\n", "no pose line"),
        ("2 0 0 0 0 2 0 0 0 0 2 0\n", r"line 1: the 3x3 block is not a rotation"),
        ("1 0 0 0 0 1 0 0 0 0 -1 0\n", r"line 1: the 3x3 block is not a rotation.*det = -1"),
    ],
)
def test_bad_kitti_content(text: str, pattern: str) -> None:
    msg = _kitti_error(text)
    assert re.search(pattern, msg), msg


def test_error_names_the_file(tmp_path: Path) -> None:
    f = tmp_path / "bad.txt"
    f.write_text("1 2 3\n")
    with pytest.raises(TrajectoryError, match=r"bad\.txt, line 1"):
        read_kitti(f)


def test_few_digit_rotations_are_accepted() -> None:
    R = Rotation.from_euler("YXZ", [0.3, 0.01, 0.02]).as_matrix()
    line = " ".join(f"{v:.4f}" for v in np.hstack([R, np.ones((3, 1))]).ravel()) + "\n"
    assert read_kitti(io.StringIO(line)).shape == (1, 4, 4)


def test_tum_quaternion_not_unit() -> None:
    with pytest.raises(TrajectoryError, match=r"line 1: quaternion .* norm 2"):
        read_tum(io.StringIO("0 1 2 3 0 0 0 2\n"))


def test_missing_path_folder_and_binary(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryError, match="does not exist"):
        read_kitti(tmp_path / "nope.txt")
    with pytest.raises(TrajectoryError, match="is a folder"):
        read_kitti(tmp_path)
    b = tmp_path / "b.txt"
    b.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(TrajectoryError, match="binary"):
        read_kitti(b)
    b.write_bytes(b"\xff\xfe\xfa 1 2 3")
    with pytest.raises(TrajectoryError, match="not UTF-8"):
        read_kitti(b)


# ---------------------------------------------------------------- shared data


@needs_predictions
def test_reads_all_authors_predictions_and_gt() -> None:
    for f in sorted(PREDICTIONS.glob("*.txt")) + sorted(KITTI_POSES.glob("*.txt")):
        T = read_kitti(f)
        assert T.ndim == 3 and T.shape[0] > 100


# ---------------------------------------------------------------- evo reads what we write


def test_evo_reads_our_files(tmp_path: Path) -> None:
    file_interface = pytest.importorskip("evo.tools.file_interface")
    T = poses(20)
    write_kitti(tmp_path / "k.txt", T)
    path = file_interface.read_kitti_poses_file(str(tmp_path / "k.txt"))
    assert np.allclose(np.array(path.poses_se3), T, atol=1e-12)

    t = np.arange(20) * 0.1 + 100.0
    write_tum(tmp_path / "t.txt", t, T)
    traj = file_interface.read_tum_trajectory_file(str(tmp_path / "t.txt"))
    assert np.allclose(traj.timestamps, t)
    assert np.allclose(np.array(traj.poses_se3), T, atol=1e-12)


def test_a_device_is_not_read_as_a_trajectory() -> None:
    """/dev/zero would never end: only regular files are read."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(TrajectoryError, match="not a regular file"):
        load_trajectory("/dev/zero")
