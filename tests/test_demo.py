"""``ramvo demo`` end to end on a few frames: data, training, prediction, evaluation, plots."""

from __future__ import annotations

import json
from pathlib import Path

from ramvo.cli import main


def test_demo_runs_end_to_end_and_resumes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--frames", "12", "--epochs", "1",
            "--set", "batch_size=4", "--set", "num_workers=0", "--set", "val_every=1"]
    code = main(args)
    assert code in (0, 1)  # 1: did not beat constant motion (one epoch on 11 pairs may not)
    text = capsys.readouterr().out
    assert "RAM-VO (demo config)" in text and "constant motion" in text
    res = json.loads((out / "results.json").read_text())
    assert res["beats_constant_motion"] == (code == 0)
    assert res["ramvo"]["n_poses"] == 12 and res["ramvo"]["rpe_trans"] > 0
    for name in ("trajectory.png", "glimpses.png", "heatmap.png"):
        assert (out / "plots" / name).stat().st_size > 0
    assert (out / "pred" / "02.txt").read_text().count("\n") == 12
    # a second run reuses the data and the finished training
    stamp = (out / "data" / "poses" / "00.txt").stat().st_mtime_ns
    assert main(args) == code
    assert (out / "data" / "poses" / "00.txt").stat().st_mtime_ns == stamp
