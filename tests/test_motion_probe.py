"""The motion probe (ramvo.experiment.motion, scripts/motion_probe.py): a run's training pairs
predicted as they are, skipped, static and swapped."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny_overrides

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "motion_probe.py"


def test_the_four_ways_have_the_true_motions_and_the_models_predictions(tiny_run, tiny_data, cache_dir):
    from ramvo.data.kitti import read_sequence
    from ramvo.experiment.motion import probe
    from ramvo.predict import Odometry

    r = probe(tiny_run, tiny_data, cache_dir=cache_dir)
    assert list(r) == ["plain", "skipped", "static", "swapped"]
    plain, skipped, static, swapped = (r[w][0] for w in r)
    # the synthetic drives go forward: two frames apart is about twice the step, backwards its negation
    assert plain > 0.1 and 1.8 * plain < skipped < 2.2 * plain
    assert static == 0.0 and np.isclose(swapped, -plain, rtol=0.05)
    # the plain predictions are the model's as prediction runs it: the mean forward step that
    # Odometry predicts for the same pairs (each training drive's pairs but its last, which has no t+2)
    vo = Odometry.from_checkpoint(tiny_run / "checkpoints" / "last.pt")
    steps = [vo.predict(read_sequence(tiny_data, name).frames).relative[:-1, 5] for name in ("00", "01")]
    assert r["plain"][1] == pytest.approx(float(np.mean(np.concatenate(steps))), abs=1e-5)
    again = probe(tiny_run / "checkpoints" / "last.pt", tiny_data, cache_dir=cache_dir)
    assert again == r


def test_cli_prints_one_row_a_run_and_writes_the_same_to_json(tiny_run, tiny_data, cache_dir, tmp_path):
    import json

    out = tmp_path / "probe.json"
    proc = subprocess.run([sys.executable, str(SCRIPT), str(tiny_run), "--data", str(tiny_data),
                           "--cache", str(cache_dir), "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in proc.stdout.splitlines() if line.startswith("| ")]
    assert len(rows) == 2 and str(tiny_run) in rows[1]
    cells = re.findall(r"([+-]\d+\.\d{3}) / ([+-]\d+\.\d{3})", rows[1])
    assert len(cells) == 4
    saved = json.loads(out.read_text())
    assert saved["command"].startswith("python scripts/motion_probe.py") and saved["rows"][0]["run"] == str(tiny_run)
    assert [(f"{saved['rows'][0][w]['true']:+.3f}", f"{saved['rows'][0][w]['predicted']:+.3f}")
            for w in ("plain", "skipped", "static", "swapped")] == cells


def test_overfit_probe_trains_and_reports_the_plain_and_reversed_predictions(tiny_data, tmp_path):
    script = SCRIPT.parent / "overfit_probe.py"
    sets = [a for o in tiny_overrides() for a in ("--set", o)]
    for kind in ("frames", "difference"):
        proc = subprocess.run([sys.executable, str(script), "--data", str(tiny_data), "--seq", "00", "--pairs", "4",
                               "--steps", "2", "--every", "1", "--input", kind, *sets],
                              capture_output=True, text=True, timeout=300,
                              env={**os.environ, "RAMVO_CACHE": str(tmp_path / "cache")})
        assert proc.returncode == 0, proc.stderr
        rows = [line for line in proc.stdout.splitlines() if re.match(r"\| \d+ \|", line)]
        assert [r.split("|")[1].strip() for r in rows] == ["1", "2"]
        assert f"input {kind}" in proc.stdout and "mean predictor's loss" in proc.stdout
