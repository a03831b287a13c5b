"""scripts/glimpse_ablation.py: each glimpse's motion taken away in turn, then given back alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import torch

from ramvo.predict import Odometry

from conftest import SCRIPTS, load_script

SCRIPT = SCRIPTS / "glimpse_ablation.py"


def test_a_frozen_glimpse_sees_frame_t_twice(tiny_run):
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    model, cfg = vo.model, vo.model.cfg
    g = torch.Generator().manual_seed(0)
    pair = torch.randn(3, 2, cfg.height, cfg.width, generator=g)
    still = pair[:, :1].expand(-1, 2, -1, -1).contiguous()
    motion_seen_by = load_script("glimpse_ablation").motion_seen_by
    with torch.no_grad():
        moving = model.infer(pair).pose
        with motion_seen_by(model, lambda t: False):
            frozen = model.infer(pair).pose
        assert torch.allclose(frozen, model.infer(still).pose, atol=1e-6)
        assert not torch.allclose(frozen, moving, atol=1e-4)
        with motion_seen_by(model, lambda t: True):
            assert torch.allclose(model.infer(pair).pose, moving, atol=1e-6)
        # the first glimpse alone frozen: not the same as every glimpse or none
        with motion_seen_by(model, lambda t: t != 0):
            first = model.infer(pair).pose
        assert not torch.allclose(first, moving, atol=1e-5) and not torch.allclose(first, frozen, atol=1e-5)
        assert torch.equal(model.infer(pair).pose, moving)  # the sensor is given back after the block
    assert "look" not in vars(model.glimpse)


def test_one_row_for_each_glimpse_frozen_and_alone(tiny_run, tiny_data, cache_dir, tmp_path):
    out = tmp_path / "ablation"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--data", str(tiny_data), "--out", str(out),
                           "--drive", f"02={tiny_run / 'checkpoints' / 'last.pt'}"],
                          capture_output=True, text=True, timeout=300, env={**os.environ, "RAMVO_CACHE": str(cache_dir)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    (drive,) = json.loads((out / "results.json").read_text())["drives"]
    T = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt").model.cfg.glimpses
    cases = [r["case"] for r in drive["rows"]]
    assert cases == ["as it is", *[f"frozen {k}" for k in range(T)], *[f"only {k}" for k in range(T)], "all frozen"]
    from ramvo.baselines.classical import gt_step_lengths
    from ramvo.data.kitti import read_sequence
    seq = read_sequence(tiny_data, "02")
    plain = gt_step_lengths(Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt").predict(seq.frames).poses)
    assert abs(drive["rows"][0]["read_step"] - plain.mean()) < 1e-6  # "as it is" is the plain prediction
    assert all(len(r["pixel"]) == 2 for r in drive["rows"] if r["glimpse"] is not None)
    assert np.isfinite([r["read_step"] for r in drive["rows"]]).all()
    assert "| frozen 0 |" in (out / "ablation.md").read_text()
