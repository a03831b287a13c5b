"""scripts/compare_rollouts.py: a checkpoint with K sampled rollouts against its policy's means."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_rollouts.py"


def test_one_row_per_rollouts_and_seed_printed_and_written(tiny_run, tiny_data, cache_dir, tmp_path):
    out = tmp_path / "rollouts.json"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--checkpoint", str(tiny_run / "checkpoints" / "last.pt"),
                           "--data", str(tiny_data), "--seq", "00", "--rollouts", "0", "2", "--seeds", "0", "1",
                           "--json", str(out)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "RAMVO_CACHE": str(cache_dir)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = [line for line in proc.stdout.splitlines() if re.match(r"\| (0 \(means\)|2) \|", line)]
    saved = json.loads(out.read_text())
    assert [(r["rollouts"], r["seed"]) for r in saved["rows"]] == [(0, None), (2, 0), (2, 1)] and len(rows) == 3
    for line, r in zip(rows, saved["rows"]):
        assert f"| {r['loss']:.3f} | {r['ate']:.3f} | {r['rpe_trans']:.4f} | {r['rpe_rot']:.4f} |" in line
    assert saved["rows"][1]["ate"] != saved["rows"][2]["ate"]  # the seed draws other locations
    assert saved["command"].startswith("python scripts/compare_rollouts.py") and saved["sequence"] == "00"
