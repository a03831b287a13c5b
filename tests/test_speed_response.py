"""scripts/speed_response.py: a drive read at 1 and 2 frames a step against its ground truth."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from ramvo.trajectory import read_kitti

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "speed_response.py"


def test_each_drive_gets_its_steps_at_one_and_two_frames(tiny_run, tiny_data, cache_dir, tmp_path):
    out = tmp_path / "speed"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--data", str(tiny_data), "--out", str(out),
                           "--drive", f"02={tiny_run / 'checkpoints' / 'last.pt'}"],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "RAMVO_CACHE": str(cache_dir)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    (row,) = json.loads((out / "results.json").read_text())["rows"]
    gt = read_kitti(tiny_data / "poses" / "02.txt")
    one, two = read_kitti(out / "02-1.txt"), read_kitti(out / "02-2.txt")
    assert len(one) == len(gt) and len(two) == (len(gt) + 1) // 2  # 1 frame in 2 kept
    true = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    assert abs(row["true_step"] - true.mean()) < 1e-9
    true2 = np.linalg.norm(np.diff(gt[::2, :3, 3], axis=0), axis=1)
    assert abs(row["true_step_2"] - true2.mean()) < 1e-9
    read = np.linalg.norm(np.diff(one[:, :3, 3], axis=0), axis=1)
    assert abs(row["read_step"] - read.mean()) < 1e-6
    assert abs(row["growth"] - row["read_step_2"] / row["read_step"]) < 1e-9
    assert f"| 02 | {row['true_step']:.3f} | {row['read_step']:.3f} |" in (out / "speed.md").read_text()
