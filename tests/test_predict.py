"""``ramvo predict`` on its happy paths, through the CLI in a subprocess."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from conftest import run_cli

from ramvo.predict import Odometry, iter_video
from ramvo.trajectory import read_kitti


def write_video(path: Path, frames: list[np.ndarray], fps: float = 10.0) -> Path:
    """Grayscale ``frames`` as a Motion-JPEG AVI (a codec every OpenCV build writes)."""
    h, w = frames[0].shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert writer.isOpened(), f"OpenCV cannot write {path}"
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def test_predict_a_video_writes_one_kitti_pose_per_frame(tiny_data: Path, tiny_run: Path, tmp_path: Path) -> None:
    images = sorted((tiny_data / "sequences" / "02" / "image_0").glob("*.png"))
    frames = [cv2.resize(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), (620, 188)) for p in images]
    video = write_video(tmp_path / "drive.avi", frames)
    ckpt, out = tiny_run / "checkpoints" / "best.pt", tmp_path / "drive.txt"

    proc = run_cli("predict", "--checkpoint", ckpt, "--video", video, "--out", out, "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr  # every announced frame was decoded
    assert proc.stdout.strip() == f"{len(frames)} poses written to {out}"
    lines = out.read_text(encoding="utf-8").splitlines()
    assert len(lines) == len(frames) and all(len(line.split()) == 12 for line in lines)
    poses = read_kitti(out)
    np.testing.assert_array_equal(poses[0], np.eye(4))
    assert np.allclose(poses[:, 3], [0, 0, 0, 1]) and not np.allclose(poses[-1], np.eye(4))
    np.testing.assert_allclose(poses[:, :3, :3] @ poses[:, :3, :3].transpose(0, 2, 1),
                               np.broadcast_to(np.eye(3), (len(frames), 3, 3)), atol=1e-6)

    # the same trajectory as the API gives for the frames OpenCV decodes from the video
    decoded = list(iter_video(video))
    assert len(decoded) == len(frames) and decoded[0].shape == frames[0].shape
    np.testing.assert_allclose(poses, Odometry.from_checkpoint(ckpt).predict(decoded).poses, atol=1e-6)
