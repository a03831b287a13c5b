"""``ramvo demo`` end to end on a few frames: data, training, prediction, evaluation, plots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ramvo.cli import main
from ramvo.demo import TEST_SEQUENCE, _beats, _synthesized
from ramvo.fileio import write_json


def test_demo_runs_end_to_end_and_resumes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--frames", "12", "--epochs", "1",
            "--set", "batch_size=4", "--set", "num_workers=0", "--set", "val_every=1"]
    code = main(args)
    text = capsys.readouterr().out
    assert "RAM-VO (demo config)" in text and "constant motion" in text
    res = json.loads((out / "results.json").read_text())
    # one epoch on 11 pairs need not win, but the flag, the exit status and the verdict must agree;
    # 12 frames are too short for t_rel's 100 m segments, so the rotation RPE decides
    model, const = res["ramvo"], res["constant_motion"]
    assert model["t_rel"] is None and const["t_rel"] is None
    beats = model["rpe_rot"] < const["rpe_rot"]
    assert res["beats_constant_motion"] == beats
    assert code == (0 if beats else 1)
    verdict = "RAM-VO beats constant motion" if beats else "RAM-VO does NOT beat constant motion"
    assert verdict in text.splitlines()[-1]
    assert res["ramvo"]["n_poses"] == 12 and res["ramvo"]["rpe_trans"] > 0
    for name in ("trajectory.png", "glimpses.png", "heatmap.png"):
        assert (out / "plots" / name).stat().st_size > 0
    assert (out / "pred" / f"{TEST_SEQUENCE}.txt").read_text().count("\n") == 12
    # the reported figures are those of the written trajectory against the held-out ground truth
    from ramvo.metrics import evaluate
    from ramvo.trajectory import read_kitti

    again = evaluate(read_kitti(out / "data" / "poses" / f"{TEST_SEQUENCE}.txt"),
                     read_kitti(out / "pred" / f"{TEST_SEQUENCE}.txt")).to_dict()
    for key in ("ate", "rpe_trans", "rpe_rot"):
        assert model[key] == pytest.approx(again[key], rel=1e-9), key
    # and the model moved: not the identity, not constant motion's figures
    assert model["rpe_trans"] != pytest.approx(const["rpe_trans"], rel=1e-6)
    # a second run reuses the data and the finished training
    stamp = (out / "data" / "poses" / "00.txt").stat().st_mtime_ns
    assert main(args) == code
    assert (out / "data" / "poses" / "00.txt").stat().st_mtime_ns == stamp


def test_data_synthesized_at_another_size_is_not_reused(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "sequences" / "00" / "image_0").mkdir(parents=True)
    (data / "poses").mkdir()
    for k in range(2):
        (data / "sequences" / "00" / "image_0" / f"{k:06d}.png").write_bytes(b"")
    (data / "poses" / "00.txt").write_text("pose\npose\n")
    marker = {"seed": 0, "frames": 2, "sequences": ["00"], "size": [300, 90]}
    write_json(data / "demo-synth.json", marker)
    assert _synthesized(data, marker)
    for old in ({k: v for k, v in marker.items() if k != "size"}, {**marker, "size": [1241, 376]}):
        write_json(data / "demo-synth.json", old)
        assert not _synthesized(data, marker)


def test_beating_constant_motion_needs_drift_and_rotation_rpe() -> None:
    const = {"t_rel": 100.0, "r_rel": 70.0, "rpe_trans": 0.35, "rpe_rot": 1.0}
    better = {"t_rel": 80.0, "r_rel": 40.0, "rpe_trans": 0.30, "rpe_rot": 0.5}
    assert _beats(better, const)
    for key, worse in (("t_rel", 110.0), ("r_rel", 75.0), ("rpe_rot", 1.2)):
        assert not _beats({**better, key: worse}, const), key
    assert _beats({**better, "rpe_trans": 0.42}, const)  # translation RPE is reported, not required
    # without t_rel and r_rel (a sequence too short for their segments): the rotation RPE decides
    short = {**const, "t_rel": None, "r_rel": None}
    assert _beats({**better, "t_rel": None, "r_rel": None}, short)
    assert not _beats({**better, "t_rel": None, "r_rel": None, "rpe_rot": 1.5}, short)


def test_readme_demo_table_is_the_committed_results_file() -> None:
    """The README's demo figures are those of docs/runs/demo/results.json, to the printed digit."""
    root = Path(__file__).resolve().parents[1]
    res = json.loads((root / "docs" / "runs" / "demo" / "results.json").read_text())
    readme = (root / "README.md").read_text()
    for label, key in (("RAM-VO (demo config)", "ramvo"), ("constant motion", "constant_motion")):
        line = next(ln for ln in readme.splitlines() if ln.startswith(label) and any(c.isdigit() for c in ln))
        printed = [float(v) for v in line[len(label):].split()]
        r = res[key]
        expected = [round(r["t_rel"], 2), round(r["r_rel"], 2), round(r["ate"], 2), round(r["rpe_trans"], 3),
                    round(r["rpe_rot"], 3)]
        assert printed == expected, (label, printed, expected)
