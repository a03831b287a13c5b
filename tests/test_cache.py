"""The frame cache: build, reuse, invalidation, interruption and resume, ``ramvo prepare``."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import (
    KITTI,
    cli_argv,
    make_kitti,
    needs_kitti,
    refused,
    run_cli,
    truncate,
)

from ramvo.data import cache as cache_mod
from ramvo.data.cache import (
    CacheBuilder,
    build_cache,
    cache_folder_name,
    dataset_cache_dir,
    default_cache_dir,
    open_cache,
)
from ramvo.data.preprocess import PreprocessSettings, load_gray, preprocess
from ramvo.errors import CacheError, DataError

SMALL = PreprocessSettings(width=120, height=36)


def _expected(paths: list[Path], settings: PreprocessSettings) -> list[np.ndarray]:
    return [preprocess(load_gray(p), settings) for p in paths]


def _assert_frames_equal(a: np.ndarray, b: np.ndarray) -> None:
    """Compare two cached arrays frame by frame (never loading either whole)."""
    assert a.shape == b.shape
    for t in range(a.shape[0]):
        np.testing.assert_array_equal(a[t], b[t], err_msg=f"frame {t}")


def test_build_open_reuse(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=10)
    cached = build_cache(root, "00", cache_dir=tmp_path / "cache", settings=SMALL, workers=1, progress=False)
    assert cached.status == "built"
    assert isinstance(cached.frames, np.memmap) and not cached.frames.flags.writeable
    assert cached.frames.shape == (10, 36, 120) and cached.frames.dtype == np.uint8
    assert cached.source_size == (124, 38) and cached.poses is not None and cached.poses.shape == (10, 4, 4)
    seq_frames = sorted((root / "sequences/00/image_0").iterdir())
    for t, expected in enumerate(_expected(seq_frames, SMALL)):
        np.testing.assert_array_equal(cached.frames[t], expected)
    assert cached.path == dataset_cache_dir(root, tmp_path / "cache") / cache_folder_name("00", SMALL)
    assert cache_folder_name("00", PreprocessSettings()) == "00"  # the default 1200x360 keeps the plain name
    manifest = json.loads((cached.path / "manifest.json").read_text())
    assert manifest["format_version"] == cache_mod.FORMAT_VERSION and manifest["frame_count"] == 10
    assert manifest["settings"] == SMALL.to_dict()
    assert [f[0] for f in manifest["sources"]["frames"]] == [p.name for p in seq_frames]
    assert manifest["sources"]["calib"][0] == "calib.txt" and manifest["sources"]["poses"][0] == "00.txt"
    assert not list(cached.path.parent.glob(".00*.partial"))

    t0 = time.perf_counter()
    again = build_cache(root, "00", cache_dir=tmp_path / "cache", settings=SMALL, workers=2, progress=False)
    assert again.status == "reused" and time.perf_counter() - t0 < 1.0
    opened = open_cache(root, "00", cache_dir=tmp_path / "cache", settings=SMALL)
    assert opened.status == "reused" and opened.frames.shape == (10, 36, 120)


def test_open_missing_or_stale_cache_says_how_to_build_it(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=3)
    cdir = tmp_path / "cache"
    with pytest.raises(CacheError, match="no cache.*ramvo prepare --data .* --sequences 00 --cache"):
        open_cache(root, "00", cache_dir=cdir)  # the default settings: what ramvo prepare builds
    with pytest.raises(CacheError, match="no cache.*build it at 120x36 with ramvo.data.cache.build_cache"):
        open_cache(root, "00", cache_dir=cdir, settings=SMALL)
    build_cache(root, "00", cache_dir=cdir, settings=SMALL, workers=1, progress=False)
    assert open_cache(root, "00", cache_dir=cdir, settings=SMALL).status == "reused"
    frame = root / "sequences/00/image_0/000001.png"
    st = frame.stat()
    os.utime(frame, ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))
    with pytest.raises(CacheError, match="no valid cache of sequence 00 in .*00.120x36-"):
        open_cache(root, "00", cache_dir=cdir, settings=SMALL)  # stale: a source frame changed


def test_invalidation(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=6)
    cdir = tmp_path / "cache"
    build = lambda s=SMALL: build_cache(root, "00", cache_dir=cdir, settings=s, workers=1, progress=False)  # noqa: E731
    assert build().status == "built"
    assert build().status == "reused"
    frame = root / "sequences/00/image_0/000002.png"
    st = frame.stat()
    os.utime(frame, ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))  # touch
    assert build().status == "built"
    assert build().status == "reused"
    assert cv2.imwrite(str(frame), np.full((38, 124), 77, np.uint8))  # new content
    rebuilt = build()
    assert rebuilt.status == "built"
    np.testing.assert_array_equal(rebuilt.frames[2], preprocess(np.full((38, 124), 77, np.uint8), SMALL))
    other = PreprocessSettings(width=60, height=18, clahe_clip=3.0)
    changed = build(other)
    assert changed.status == "built" and changed.frames.shape == (6, 18, 60)
    assert build(other).status == "reused"
    # each settings has its own folder: switching back and forth rebuilds nothing
    assert build().status == "reused" and build(other).status == "reused"
    assert changed.path.parent == rebuilt.path.parent and changed.path.name.startswith("00.60x18-")
    # poses are read from the dataset, not cached: editing them needs no rebuild
    (root / "poses" / "00.txt").write_text((root / "poses" / "00.txt").read_text())
    assert build(other).status == "reused"


def test_corrupt_frame_leaves_no_cache_and_the_next_run_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cache_mod, "CHUNK_SIZE", 4)
    root = make_kitti(tmp_path / "data", n=22)
    bad = root / "sequences/00/image_0/000017.png"
    good_bytes = bad.read_bytes()
    truncate(bad)
    cdir = tmp_path / "cache"
    with pytest.raises(DataError, match=f"cannot decode frame {bad}"):
        build_cache(root, "00", cache_dir=cdir, settings=SMALL, workers=2, progress=False)
    base = dataset_cache_dir(root, cdir)
    assert not (base / cache_folder_name("00", SMALL)).exists()
    assert (base / f".{cache_folder_name('00', SMALL)}.partial").exists()
    with pytest.raises(CacheError):
        open_cache(root, "00", cache_dir=cdir, settings=SMALL)
    partial = base / f".{cache_folder_name('00', SMALL)}.partial"
    progress = json.loads((partial / "progress.json").read_text())
    assert progress["done"] and "4" not in progress["done"]  # chunk 4 holds frame 17

    bad.write_bytes(good_bytes)
    resumed = build_cache(root, "00", cache_dir=cdir, settings=SMALL, workers=2, progress=False)
    assert resumed.status == "resumed"
    assert not partial.exists()
    clean = build_cache(root, "00", cache_dir=tmp_path / "clean", settings=SMALL, workers=1, progress=False)
    assert clean.status == "built"
    _assert_frames_equal(resumed.frames, clean.frames)


def test_partial_chunks_with_changed_sources_are_redone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cache_mod, "CHUNK_SIZE", 3)
    root = make_kitti(tmp_path / "data", n=9)
    last = root / "sequences/00/image_0/000008.png"
    last_bytes = last.read_bytes()
    truncate(last)
    cdir = tmp_path / "cache"
    with pytest.raises(DataError):
        build_cache(root, "00", cache_dir=cdir, settings=SMALL, workers=1, progress=False)
    # frame 1 changes between the runs: its finished chunk must not be kept
    assert cv2.imwrite(str(root / "sequences/00/image_0/000001.png"), np.full((38, 124), 9, np.uint8))
    last.write_bytes(last_bytes)
    resumed = build_cache(root, "00", cache_dir=cdir, settings=SMALL, workers=1, progress=False)
    assert resumed.status == "resumed"
    np.testing.assert_array_equal(resumed.frames[1], preprocess(np.full((38, 124), 9, np.uint8), SMALL))


def test_frames_of_different_sizes(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=4)
    assert cv2.imwrite(str(root / "sequences/00/image_0/000003.png"), np.zeros((50, 60), np.uint8))
    with pytest.raises(DataError, match="differ in size") as info:
        build_cache(root, "00", cache_dir=tmp_path / "cache", settings=SMALL, workers=1, progress=False)
    assert "60x50 from 000003.png" in str(info.value)  # the odd frame itself, not its chunk


def test_cache_locations(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAMVO_CACHE", str(tmp_path / "a"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "a"
    monkeypatch.delenv("RAMVO_CACHE")
    assert default_cache_dir() == tmp_path / "xdg" / "ramvo"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == Path.home() / ".cache" / "ramvo"
    one, two = dataset_cache_dir(tmp_path / "d1", tmp_path / "c"), dataset_cache_dir(tmp_path / "d2", tmp_path / "c")
    assert one.parent == two.parent == tmp_path / "c" and one != two
    root = make_kitti(tmp_path / "data", n=2)
    with pytest.raises(CacheError, match="inside the dataset folder"):
        build_cache(root, "00", cache_dir=root / "cache", settings=SMALL, workers=1, progress=False)


def test_cached_sequence_pickles_as_a_path(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=40)
    cached = build_cache(root, "00", cache_dir=tmp_path / "cache", settings=PreprocessSettings(), workers=1,
                         progress=False)
    blob = pickle.dumps(cached)
    assert len(blob) < cached.nbytes / 100
    back = pickle.loads(blob)
    assert isinstance(back.frames, np.memmap) and not back.frames.flags.writeable
    np.testing.assert_array_equal(back.frames[39], cached.frames[39])


def test_builder_shares_one_pool(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", "00", n=5)
    make_kitti(root, "01", n=4, seed=1)
    with CacheBuilder(root, tmp_path / "cache", SMALL, workers=2, progress=False) as builder:
        first = builder.build("00")
        pool = builder._pool
        second = builder.build("01")
        assert builder._pool is pool is not None
    assert builder._pool is None
    assert (first.status, second.status) == ("built", "built")
    assert len(first) == 5 and len(second) == 4


# ---------------------------------------------------------------- ramvo prepare


def test_cli_prepare_builds_then_reuses(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", "00", n=4)
    make_kitti(root, "01", n=3, poses=False, times=False)
    args = ("prepare", "--data", str(root), "--cache", str(tmp_path / "cache"))
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    folder = dataset_cache_dir(root, tmp_path / "cache")
    assert f"cache folder: {folder}" in first.stdout
    assert "00: 4 frames, 1.7 MB, built" in first.stdout and "01: 3 frames, 1.3 MB, built" in first.stdout
    assert "frame" in first.stderr  # the progress bar
    second = run_cli(*args, "--sequences", "01")
    assert second.returncode == 0 and "01: 3 frames, 1.3 MB, reused" in second.stdout and "00:" not in second.stdout


def test_cli_bad_workers(tmp_path: Path) -> None:
    root = make_kitti(tmp_path / "data", n=2)
    proc = run_cli("prepare", "--data", str(root), "--workers", "0", "--cache", str(tmp_path / "c"))
    refused(proc, "prepare", "--workers must be at least 1")


@needs_kitti
def test_killed_prepare_leaves_no_cache_and_resumes(tmp_path: Path) -> None:
    """Kill ``ramvo prepare`` mid-build (SIGKILL), then finish it; compare with a clean preprocessing."""
    cdir = tmp_path / "cache"
    base = dataset_cache_dir(KITTI, cdir)
    progress_file = base / ".00.partial" / "progress.json"
    proc = subprocess.Popen(
        cli_argv("prepare", "--data", KITTI, "--sequences", "00", "--cache", cdir, "--workers", "1", "--no-progress"),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if json.loads(progress_file.read_text())["done"]:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.01)
        assert proc.poll() is None, "the build finished before it could be interrupted"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (base / "00").exists()
    done = len(json.loads(progress_file.read_text())["done"])
    assert 0 < done < 10

    again = run_cli("prepare", "--data", str(KITTI), "--sequences", "00", "--cache", str(cdir), "--no-progress")
    assert again.returncode == 0, again.stderr
    assert "00: 300 frames, 129.6 MB, resumed" in again.stdout
    assert "resuming a previous build" in again.stderr
    cached = open_cache(KITTI, "00", cache_dir=cdir)
    frames = sorted((KITTI / "sequences/00/image_0").iterdir())
    for t, path in enumerate(frames):
        np.testing.assert_array_equal(cached.frames[t], preprocess(load_gray(path)), err_msg=path.name)
    reuse = run_cli("prepare", "--data", str(KITTI), "--sequences", "00", "--cache", str(cdir))
    assert reuse.returncode == 0 and "00: 300 frames, 129.6 MB, reused" in reuse.stdout
