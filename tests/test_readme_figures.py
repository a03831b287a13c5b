"""The README's result figures are those of the committed results files, to the printed digit."""

from __future__ import annotations

import json
import re
from pathlib import Path

from ramvo.experiment.engines import summarise_engines

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

#: The README's rows of "Metric VO on the drives left out": label start -> engine.
ENGINE_LABELS = {  # the first label a row starts with names its engine
    "RAM-VO alone, `--prior planar`": "learned-planar",
    "RAM-VO alone": "learned",
    "`--geometry epipolar` (RAM-VO's step a pair)": "epipolar",
    "`--geometry epipolar --scale smooth`": "epipolar-smooth",
    "`--geometry epipolar --scale ground`": "epipolar-ground",
    "classical VO with the ground truth's step lengths": "classical-gt",
    "constant motion": "constant",
}
COLUMNS = (("t_rel", 1), ("r_rel", 2), ("ate", 2), ("rpe_trans", 3), ("rpe_rot", 3), ("scale_err", 3))


def _cells(line: str) -> list[str]:
    return [c.strip().replace("**", "") for c in line.strip().strip("|").split("|")]


def test_the_engines_table_is_docs_runs_engines_blend_results():
    res = json.loads((ROOT / "docs" / "runs" / "engines-blend" / "results.json").read_text())
    means = {m["engine"]: m for m in summarise_engines(res["rows"])}
    start = README.index("| mean over 00, 02, 05, 07 |")
    table = README[start:README.index("\n\n", start)].splitlines()[2:]
    seen = set()
    for line in table:
        cells = _cells(line)
        engine = next(e for label, e in ENGINE_LABELS.items() if cells[0].startswith(label))
        seen.add(engine)
        for (key, digits), printed in zip(COLUMNS, cells[1:]):
            assert float(printed) == round(means[engine][key], digits), (engine, key, printed)
    assert seen == set(ENGINE_LABELS.values())


def test_the_07_figures_are_docs_runs_bundled_07_results():
    res = json.loads((ROOT / "docs" / "runs" / "bundled-07" / "results.json").read_text())
    by_pred = {Path(p["pred"]).stem: p for p in res["pairs"]}
    text = " ".join(README.split())
    for name, phrase in (("07-learned", "with the default prediction"), ("07-epipolar", "with `--geometry epipolar`"),
                         ("07-ground", "with `--scale ground`")):
        m = re.search(r"([\d.]+) m, (?:RPE )?([\d.]+) m / ([\d.]+) deg " + re.escape(phrase), text)
        assert m, phrase
        r = by_pred[name]
        assert [float(v) for v in m.groups()] == [round(r["ate"], 3), round(r["rpe_trans"], 4),
                                                  round(r["rpe_rot"], 4)], name


def test_the_cost_table_is_docs_runs_engines_bench_pipeline():
    rows = json.loads((ROOT / "docs" / "runs" / "engines" / "bench-pipeline.json").read_text())
    bench = {(r["engine"], r["geometry"]): r for r in rows if r.get("config") == "predict"}
    start = README.index("| engine, geometry | frames/s |")
    table = README[start:README.index("\n\n", start)].splitlines()[2:]
    seen = set()
    for line in table:
        cells = _cells(line)
        engine, geometry = (c.strip() for c in cells[0].split(",", 1))
        geometry = "epipolar-ground" if "--scale ground" in geometry else geometry
        r = bench[(engine, geometry)]
        seen.add((engine, geometry))
        assert float(cells[1]) == round(r["frames_s"], 1) and float(cells[2]) == round(r["model_pairs_s"], 1)
        assert float(cells[4]) == round(r["cpu_bound_frames_s"])
        stages = [round(r["cpu_ms"][k], 1) for k in ("decode", "preprocess", "forward")]
        assert [float(v) for v in cells[3].split(",")[:3]] == stages, (engine, geometry)
        tracking = cells[3].split(",")[3].strip()
        expected = ("-" if "track" not in r["cpu_ms"] else f"{r['cpu_ms']['track']:.1f}"
                    + (f" + {r['cpu_ms']['ground']:.1f}" if "ground" in r["cpu_ms"] else ""))
        assert tracking == expected, (engine, geometry)
    assert seen == set(bench)
