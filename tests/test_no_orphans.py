"""No process of ramvo outlives the command: after SIGINT, SIGTERM or SIGKILL, nothing that the
command started (found by a marker in the environment, which every descendant inherits) lives on."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from conftest import cli_argv, make_kitti

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")


def _marked(marker: str) -> list[int]:
    """Pids of live processes whose environment holds ``marker``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if marker.encode() in (entry / "environ").read_bytes():
                status = (entry / "status").read_text()
                if "\nState:\tZ" not in status:  # a zombie is already dead
                    found.append(int(entry.name))
        except OSError:
            continue
    return found


def _start(args: list[object], tmp_path: Path) -> tuple[subprocess.Popen, str]:
    marker = f"RAMVO_ORPHAN_MARKER={uuid.uuid4().hex}"
    env = {**os.environ, marker.split("=")[0]: marker.split("=")[1]}
    proc = subprocess.Popen(cli_argv(*args), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            cwd=tmp_path)
    return proc, marker


def _kill_when_busy(proc: subprocess.Popen, marker: str, sig: int, seconds: float) -> None:
    """Send ``sig`` once the command has worked ``seconds`` (it must still be running), then check
    that no marked process survives it."""
    time.sleep(seconds)
    assert proc.poll() is None, "the command ended before it could be killed: give it more work"
    proc.send_signal(sig)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 10
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _marked(marker), f"processes outlived the command: {_marked(marker)}"


@pytest.fixture(scope="module")
def big_folder(tmp_path_factory) -> Path:
    """1,200 frames of blurred noise at KITTI's size: several seconds of work for prepare and predict, on
    a fast idle machine too."""
    root = tmp_path_factory.mktemp("orphans")
    return make_kitti(root, n=1200, size=(1241, 376), ext=".jpg")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_prepare_leaves_no_process(big_folder, tmp_path, sig):
    proc, marker = _start(["prepare", "--data", big_folder, "--cache", tmp_path / "cache", "--workers", 2,
                           "--no-progress"], tmp_path)
    _kill_when_busy(proc, marker, sig, 3.0)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_predict_leaves_no_process(big_folder, tmp_path, sig):
    proc, marker = _start(["predict", "--checkpoint", "kitti-subset", "--images", big_folder / "sequences" / "00",
                           "--out", tmp_path / "t.txt", "--geometry", "epipolar", "--no-progress"], tmp_path)
    _kill_when_busy(proc, marker, sig, 8.0)
    assert not (tmp_path / "t.txt").exists()
