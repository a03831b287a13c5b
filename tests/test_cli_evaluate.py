"""``ramvo evaluate`` in a subprocess: tables, JSON, plots and every refusal."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import KITTI_POSES, PREDICTIONS, needs_predictions, refused, run_cli

from ramvo.trajectory import read_kitti, write_kitti


def evaluate(*args: object) -> subprocess.CompletedProcess[str]:
    return run_cli("evaluate", *args)


def refused_evaluate(proc: subprocess.CompletedProcess[str], *names: str) -> str:
    """A clean refusal of ``ramvo evaluate`` (see :func:`refused`), with nothing on stdout."""
    assert proc.stdout == "", proc.stdout
    return refused(proc, "evaluate", *names)


def line_poses(n: int, scale: float = 1.0, step: float = 1.5) -> np.ndarray:
    """``[n, 4, 4]`` gently curving path, ``step`` metres per frame times ``scale``."""
    T = np.tile(np.eye(4), (n, 1, 1))
    a = np.linspace(0, 1.0, n)
    T[:, 0, 3] = 30 * np.sin(a) * scale
    T[:, 2, 3] = np.arange(n) * step * scale
    return T


@pytest.fixture
def pair(tmp_path: Path) -> tuple[Path, Path]:
    gt, pred = tmp_path / "00.txt", tmp_path / "00_run.txt"
    write_kitti(gt, line_poses(200))
    write_kitti(pred, line_poses(200, scale=1.05))
    return gt, pred


# ---------------------------------------------------------------- normal use


@needs_predictions
def test_done_when_command(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = evaluate("--gt", KITTI_POSES / "00.txt", "--pred", PREDICTIONS / "00_ppo_1024.txt", "--truncate",
                    "--plot", out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    text = proc.stdout
    assert "t_rel[%]" in text and "r_rel[deg/100m]" in text and "ATE[m]" in text
    assert "00.txt vs 00_ppo_1024.txt" in text
    assert "4541 poses" in text and "4480" in text
    for length in range(100, 900, 100):
        assert f"\n{length} " in text
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["00_ppo_1024_segments.png", "00_ppo_1024_trajectory.png"]
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    saved = json.loads((out / "evaluation.json").read_text())
    assert saved["n_poses"] == 4480 and saved["t_rel"] > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_json_single_pair(pair: tuple[Path, Path]) -> None:
    gt, pred = pair
    proc = evaluate("--gt", gt, "--pred", pred, "--json", "--align", "sim3")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    for key in ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot", "align", "n_poses", "per_length", "n_segments"):
        assert key in d
    assert d["align"] == "sim3" and d["n_poses"] == 200
    assert d["scale"] == pytest.approx(1 / 1.05, rel=1e-6)
    assert d["ate"] == pytest.approx(0, abs=1e-6)
    assert d["t_rel"] == pytest.approx(5.0, abs=0.2)


def test_text_table(pair: tuple[Path, Path]) -> None:
    gt, pred = pair
    proc = evaluate("--gt", gt, "--pred", pred)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    header = next(line for line in lines if line.startswith("pair"))
    assert header.split() == ["pair", "poses", "t_rel[%]", "r_rel[deg/100m]", "ATE[m]", "RPE_trans[m]", "RPE_rot[deg]"]
    assert any(line.startswith("length[m]") for line in lines)


def test_short_trajectory_note(tmp_path: Path) -> None:
    gt, pred = tmp_path / "gt.txt", tmp_path / "pred.txt"
    straight = np.tile(np.eye(4), (40, 1, 1))
    straight[:, 2, 3] = np.arange(40) * 1.5  # 58.5 m
    write_kitti(gt, straight)
    write_kitti(pred, line_poses(40, scale=1.1))
    proc = evaluate("--gt", gt, "--pred", pred)
    assert proc.returncode == 0, proc.stderr
    assert "no 100 m segment: trajectory is only 58.5 m long; t_rel/r_rel undefined, see ATE and RPE" in proc.stdout
    proc = evaluate("--gt", gt, "--pred", pred, "--json", "--plot", tmp_path / "plots")
    d = json.loads(proc.stdout)
    assert d["t_rel"] is None and d["r_rel"] is None and d["n_segments"] == 0 and "note" in d
    assert "NaN" not in proc.stdout
    assert len(list((tmp_path / "plots").glob("*.png"))) == 2


@needs_predictions
def test_short_07_prefix(tmp_path: Path) -> None:
    gt = tmp_path / "07.txt"
    write_kitti(gt, read_kitti(KITTI_POSES / "07.txt")[:160])
    proc = evaluate("--gt", gt, "--pred", gt)
    assert proc.returncode == 0, proc.stderr
    assert "no 100 m segment: trajectory is only 90.6 m long; t_rel/r_rel undefined, see ATE and RPE" in proc.stdout


def test_tum_format(tmp_path: Path) -> None:
    from ramvo.trajectory import write_tum

    gt, pred = tmp_path / "gt.tum", tmp_path / "pred.tum"
    write_tum(gt, np.arange(120) * 0.1, line_poses(120))
    write_tum(pred, np.arange(120) * 0.1, line_poses(120, scale=0.9))
    proc = evaluate("--gt", gt, "--pred", pred, "--format", "tum", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["n_poses"] == 120
    refused_evaluate(evaluate("--gt", gt, "--pred", pred), "gt.tum, line 1", "has 8 numbers", "--format tum")


# ---------------------------------------------------------------- several pairs


def test_repeated_pairs_and_mean(tmp_path: Path) -> None:
    files = []
    for i, s in enumerate((1.05, 1.2)):
        g, p = tmp_path / f"g{i}.txt", tmp_path / f"p{i}.txt"
        write_kitti(g, line_poses(150))
        write_kitti(p, line_poses(150, scale=s))
        files += ["--gt", g, "--pred", p]
    proc = evaluate(*files, "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert [x["pred"] for x in d["pairs"]] == ["p0.txt", "p1.txt"]
    assert d["mean"]["t_rel"] == pytest.approx((d["pairs"][0]["t_rel"] + d["pairs"][1]["t_rel"]) / 2)
    text = evaluate(*files).stdout
    assert "mean (2 pairs)" in text


def test_dirs_match_by_leading_number(tmp_path: Path) -> None:
    gdir, pdir = tmp_path / "gt", tmp_path / "pred"
    gdir.mkdir()
    pdir.mkdir()
    for seq in ("00", "05"):
        write_kitti(gdir / f"{seq}.txt", line_poses(130))
    for name in ("00_ppo_1024", "00_reinforce", "05", "99_lost"):
        write_kitti(pdir / f"{name}.txt", line_poses(130, scale=1.1))
    proc = evaluate("--gt-dir", gdir, "--pred-dir", pdir, "--json", "--plot", tmp_path / "plots")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert [(x["gt"], x["pred"]) for x in d["pairs"]] == [
        ("00.txt", "00_ppo_1024.txt"), ("00.txt", "00_reinforce.txt"), ("05.txt", "05.txt"),
    ]
    assert "99_lost.txt" in proc.stderr
    assert d["mean"]["n_pairs"] == 3
    assert len(list((tmp_path / "plots").glob("*.png"))) == 6


# ---------------------------------------------------------------- refusals


@needs_predictions
def test_length_mismatch_names_both_counts() -> None:
    proc = evaluate("--gt", KITTI_POSES / "00.txt", "--pred", PREDICTIONS / "00_ppo_1024.txt")
    refused_evaluate(proc, "4541", "4480", "--truncate")


def _bad_file(tmp_path: Path, content: bytes) -> Path:
    f = tmp_path / "bad.txt"
    f.write_bytes(content)
    return f


GOOD_LINE = b"1 0 0 0 0 1 0 0 0 0 1 0\n"


@pytest.mark.parametrize(
    "content, fragments",
    [
        (GOOD_LINE + b"1 0 0 0 0 1 0 0 0 0 1\n", ["bad.txt, line 2", "has 11 numbers", "--format tum"]),
        (GOOD_LINE + b"1 0 0 0 0 1 0 x 0 0 1 0\n", ["bad.txt, line 2", "'x' is not a number"]),
        (b"1 0 0 0 0 1 0 nan 0 0 1 0\n", ["bad.txt, line 1", "nan"]),
        (b"", ["bad.txt", "no pose line"]),
        (b"\x00\x01\x02binary\x00", ["bad.txt", "binary"]),
        (b"3 0 0 0 0 1 0 0 0 0 1 0\n", ["bad.txt, line 1", "not a rotation"]),
    ],
)
def test_bad_files(tmp_path: Path, pair: tuple[Path, Path], content: bytes, fragments: list[str]) -> None:
    gt, _ = pair
    refused_evaluate(evaluate("--gt", gt, "--pred", _bad_file(tmp_path, content)), *fragments)


def test_missing_path_and_folder(tmp_path: Path, pair: tuple[Path, Path]) -> None:
    gt, _ = pair
    refused_evaluate(evaluate("--gt", gt, "--pred", tmp_path / "nope.txt"), "nope.txt does not exist")
    refused_evaluate(evaluate("--gt", tmp_path, "--pred", gt), "is a folder")


def test_argument_combinations(tmp_path: Path, pair: tuple[Path, Path]) -> None:
    gt, pred = pair
    refused_evaluate(evaluate(), "nothing to evaluate")
    refused_evaluate(evaluate("--gt", gt), "1 --gt but 0 --pred")
    refused_evaluate(evaluate("--gt", gt, "--pred", pred, "--gt-dir", tmp_path), "not both")
    refused_evaluate(evaluate("--gt-dir", tmp_path), "go together")
    refused_evaluate(evaluate("--gt-dir", tmp_path / "x", "--pred-dir", tmp_path), "does not exist")
    empty = tmp_path / "empty"
    empty.mkdir()
    refused_evaluate(evaluate("--gt-dir", tmp_path, "--pred-dir", empty), "no .txt file")


def test_plot_path_is_checked_before_work(tmp_path: Path, pair: tuple[Path, Path]) -> None:
    gt, pred = pair
    blocker = tmp_path / "file"
    blocker.write_text("x")
    refused_evaluate(evaluate("--gt", gt, "--pred", pred, "--plot", blocker), "not a folder")


def test_help_is_fast() -> None:
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "ramvo", "evaluate", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert "--truncate" in proc.stdout
    for heavy in ("numpy", "matplotlib", "torch", "scipy"):
        assert f" {heavy}\n" not in proc.stderr and f" {heavy}." not in proc.stderr
