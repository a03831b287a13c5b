"""`ramvo bench`: counts, the timing harness, one measured row per engine, the baselines, the table.

No assertion here depends on how fast this machine is: timings are checked
for presence, sign and their arithmetic relations only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from ramvo import bench
from ramvo.bench import (
    KITTI_ENV,
    NO_KITTI,
    BenchOptions,
    TrainStep,
    counts,
    format_table,
    resolve_config,
    time_calls,
)
from ramvo.cli import main
from ramvo.configs import PRESETS, get_config
from ramvo.device import cpu_info
from ramvo.errors import BenchError, ConfigError
from ramvo.model.ramvo import RamVO

TINY = ("height=64", "width=160", "hidden=16", "glimpses=3")
"""Overrides that make any preset quick to build, run and train."""
QUICK = dict(threads=1, overrides=TINY, warmup=1, latency_runs=3, latency_seconds=0.0,
             max_seconds=2.0, throughput_batch=2, train_batch=2, train_steps=2, isolate=False)
"""Options for measured rows in a few seconds."""


def run_json(args: list[str], capsys: pytest.CaptureFixture) -> list[dict]:
    assert main(["bench", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


# ---- counts ----------------------------------------------------------------------

def test_no_timing_json_prints_the_counts(capsys: pytest.CaptureFixture):
    (row,) = run_json(["--config", "ppo-256", "--no-timing"], capsys)
    assert row["config"] == "ppo-256" and row["engine"] == "torch"
    assert row["params"] == 2_965_254 and row["params_total"] > row["params"]
    assert row["gflop_per_pair"] == pytest.approx(2 * row["macs_per_pair"] / 1e9)
    assert 0.9 < row["gflop_per_pair"] < 1.0  # the prototype's 0.96 GFLOP per pair
    assert row["data_fraction"] == pytest.approx(0.0569, abs=5e-5)
    assert "latency_ms" not in row
    # every glimpse reads the glimpse network's and the core's weights again
    assert row["weight_mb_per_pair"] > 8 * 4 * row["params"] / 1e6 * 0.5


def test_weight_bytes_count_each_call_of_each_layer():
    from ramvo.model.cost import weight_bytes_by_part, weight_bytes_per_pair

    cfg = get_config("ppo-1024")
    parts = weight_bytes_by_part(cfg)
    h, t = cfg.hidden, cfg.glimpses
    # two LSTM cells (inputs g of 512 and H), each read once per glimpse: 4H(in+H) weights, 8H biases
    lstm = [4 * h * (n_in + h) + 8 * h for n_in in (512, h)]
    assert parts["core"] == t * 4 * sum(lstm)
    assert weight_bytes_per_pair(cfg) == sum(parts.values()) - parts["baseliner"]
    deepvo = get_config("deepvo")
    from ramvo.model.deepvo import deepvo_param_count

    assert weight_bytes_per_pair(deepvo) == 4 * deepvo_param_count(deepvo)


def test_no_timing_works_for_every_preset_and_the_baselines(capsys: pytest.CaptureFixture):
    names = [*PRESETS, "classical"]
    args = [a for name in names for a in ("--config", name)]
    rows = run_json([*args, "--no-timing", "--engine", "both"], capsys)
    assert [r["config"] for r in rows if r["engine"] == "torch"] == list(PRESETS)
    for r in rows:
        assert (r["params"] == 0) == (r["config"] == "classical") and 0 < r["data_fraction"] <= 1, r
    classical = next(r for r in rows if r["config"] == "classical")
    assert classical["engine"] == "opencv" and classical["whole_image"]
    deepvo = next(r for r in rows if r["config"] == "deepvo")
    ramvo = next(r for r in rows if r["config"] == "ppo-256")
    assert deepvo["data_fraction"] == 1.0 and deepvo["whole_image"] and not ramvo["whole_image"]
    assert deepvo["gflop_per_pair"] > 20 * ramvo["gflop_per_pair"]
    assert "cpu" not in ramvo  # counts only: no measurement, no machine
    # the readable table of counts has no empty timing columns
    assert main(["bench", "--config", "ppo-256", "--config", "classical", "--no-timing"]) == 0
    table = capsys.readouterr().out
    assert "ppo-256" in table and "2.97M" in table and "lat ms" not in table


def test_unknown_config_and_engine_are_clear_errors(capsys: pytest.CaptureFixture):
    assert main(["bench", "--config", "ppo-257", "--no-timing"]) == 1
    assert "valid names" in capsys.readouterr().err
    with pytest.raises(BenchError, match="unknown engine"):
        bench.run_bench(["ppo-256"], BenchOptions(engines=("tvm",), timing=False))
    with pytest.raises(BenchError, match="nothing to measure"):
        bench.run_bench([], BenchOptions(timing=False))
    with pytest.raises(ConfigError):
        resolve_config("ppo-256", ["hidden=many"])


def test_every_name_is_resolved_before_anything_is_measured():
    with pytest.raises(ConfigError, match="valid names"):
        bench.run_bench(["ppo-256", "deepvo-large"], BenchOptions(isolate=False))
    with pytest.raises(BenchError, match="'classical' takes no overrides"):
        resolve_config("classical", ["hidden=16"])


def test_counts_of_classical_and_a_network():
    assert counts("classical", None)["macs_per_pair"] is None
    row = counts("demo", get_config("demo"))
    cfg = get_config("demo")  # 4 glimpses of 3 x 32 x 32 on its 300 x 90 frames
    assert row["data_fraction"] == pytest.approx(4 * 3 * 32 * 32 / (300 * 90)) == pytest.approx(0.4551, abs=1e-4)
    assert (cfg.glimpses, cfg.height, cfg.width) == (4, 90, 300)


# ---- timing harness ------------------------------------------------------------------

def test_time_calls_counts_its_runs():
    calls = []
    t = time_calls(lambda: calls.append(1), warmup=2, min_runs=5, min_seconds=0.0)
    assert t.runs == 5 and len(calls) == 7
    assert 0 <= t.min <= t.median <= t.max
    # a time limit stops a slow loop, but never before 3 runs
    t = time_calls(lambda: None, warmup=0, min_runs=10**6, min_seconds=0.0, max_seconds=0.0)
    assert t.runs == 3


def test_matmul_gflops_is_positive():
    assert bench.matmul_gflops(1, n=256, runs=2) > 0


def test_matvec_bandwidth_is_positive():
    assert bench.matvec_gb_s(1, 1e6, runs=2) > 0


# ---- measured rows -------------------------------------------------------------------

@pytest.mark.parametrize("engine", ["torch", "onnx"])
def test_bench_row_measures_everything(engine: str):
    if engine == "onnx":
        pytest.importorskip("onnxruntime")
    row = bench.bench_row("ppo-256", engine, BenchOptions(**QUICK))
    assert row["engine"] == engine and row["threads"] == 1
    for key in ("latency_ms", "latency_ms_min", "latency_ms_max", "throughput_pairs_s",
                "matmul_gflops", "floor_ms", "fraction_of_floor", "peak_rss_mb"):
        assert math.isfinite(row[key]) and row[key] > 0, key
    assert row["latency_ms_min"] <= row["latency_ms"] <= row["latency_ms_max"]
    assert row["latency_runs"] >= 3 and row["throughput_batch"] == 2
    assert row["floor_ms"] == pytest.approx(row["gflop_per_pair"] / row["matmul_gflops"] * 1000)
    assert not row["whole_image"] and row["throughput_batch"] == QUICK["throughput_batch"]
    assert row["fraction_of_floor"] == pytest.approx(row["floor_ms"] / row["latency_ms"])
    assert row["memory_floor_ms"] == pytest.approx(row["weight_mb_per_pair"] / row["matvec_gb_s"])
    if engine == "torch":
        assert row["train_samples_s"] > 0 and row["train_batch"] == 2 and row["train_precision"] == "fp32"
    else:
        assert "train_samples_s" not in row  # training runs in PyTorch only
        assert row["max_abs_diff"] < 1e-5


def test_train_step_is_the_trainers_step(tmp_path: Path):
    """The benchmark's training step changes the weights exactly as Trainer.train_step does."""
    from ramvo.train.trainer import Trainer, TrainOptions

    cfg = get_config("ppo-256", [*TINY, "ppo_updates=3"])
    trainer = Trainer(cfg, TrainOptions(data=tmp_path, split="none", out=tmp_path / "run",
                                        progress=False))
    trainer._build()
    model = RamVO(cfg)
    model.load_state_dict(trainer.model.state_dict())
    before = {k: v.clone() for k, v in model.state_dict().items()}
    step = TrainStep(model, cfg)
    g = torch.Generator().manual_seed(0)
    pair, target = torch.randn(3, 2, cfg.height, cfg.width, generator=g), torch.randn(3, 6, generator=g)
    for _ in range(2):
        torch.manual_seed(1)
        trainer.train_step(pair, target)
        torch.manual_seed(1)
        step(pair, target)
    ours, theirs = model.state_dict(), trainer.model.state_dict()
    for name, value in theirs.items():
        torch.testing.assert_close(ours[name], value, rtol=1e-5, atol=1e-6, msg=name)
    for part in ("glimpse.", "core.", "regressor.", "locator.", "baseliner."):
        # every part moved: the supervised step, and the PPO refinement for the policy
        assert any(not torch.equal(v, before[k]) for k, v in ours.items() if k.startswith(part)), part


def test_classical_row_on_generated_frames(tmp_path: Path):
    opts = BenchOptions(threads=1, kitti_root=str(tmp_path), stream=True, stream_frames=3)
    row = bench.bench_classical(opts, pairs=3)
    assert row["params"] == 0 and row["engine"] == "opencv"
    assert row["frames"].startswith("synthetic 1241x376")
    assert row["latency_ms"] > 0 and row["latency_runs"] == 3
    assert row["stream_frames_s"] > 0 and row["stream_source"] == "generated png"


def test_stream_row_decodes_real_or_generated_frames(tmp_path: Path):
    opts = BenchOptions(**{**QUICK, "stream": True, "stream_frames": 3,
                           "kitti_root": str(tmp_path)})
    row = bench.bench_row("glimpses-4", "torch", opts)
    assert row["stream_frames_s"] > 0 and row["stream_source"] == "generated png"


def test_frames_come_from_data_or_ramvo_kitti_and_say_when_neither_is_given(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture):
    monkeypatch.delenv(KITTI_ENV, raising=False)
    assert BenchOptions().root() is None
    files, source = bench.frame_files(2, None, tmp_path)
    assert len(files) == 2 and source == f"generated png ({NO_KITTI})" and "RAMVO_KITTI" in NO_KITTI
    monkeypatch.setenv(KITTI_ENV, str(tmp_path / "env"))
    assert BenchOptions().root() == tmp_path / "env"
    assert BenchOptions(kitti_root=str(tmp_path)).root() == tmp_path  # --data first
    # a folder named by the environment must hold frames, as one named by --data must
    assert main(["bench", "--config", "ppo-256", "--no-timing"]) == 1
    err = capsys.readouterr().err
    assert f"{KITTI_ENV}={tmp_path / 'env'}: no frames in" in err and "\n" not in err.strip()


def test_preprocess_rows(tmp_path: Path):
    rows = bench.bench_preprocess(BenchOptions(kitti_root=str(tmp_path)), frames=4, repeats=1)
    assert [r["workers"] for r in rows] == [1, 2]
    assert all(r["frames_s"] > 0 and r["frames"] == 4 for r in rows)


def test_synth_row():
    row = bench.bench_synth(frames=2)
    assert row["config"] == "synth" and row["frames"] == 2 and row["frames_s"] > 0


def test_isolated_run_through_the_cli(capsys: pytest.CaptureFixture):
    """One real `ramvo bench` run: the row is measured in a fresh process and comes back."""
    rows = run_json(["--config", "glimpses-4", *[a for o in TINY for a in ("--set", o)],
                     "--threads", "1", "--quick"], capsys)
    (row,) = rows
    assert "error" not in row, row.get("error")
    assert row["latency_ms"] > 0 and row["train_samples_s"] > 0 and row["peak_rss_mb"] > 50
    assert row["cpu"] == cpu_info().model and row["cpu_extensions"] == list(cpu_info().extensions)


# ---- table -----------------------------------------------------------------------

def test_table_shows_rows_errors_ratios_and_data():
    rows = [
        {"config": "ppo-256", "engine": "onnx", "params": 2_965_254, "gflop_per_pair": 0.956,
         "data_fraction": 0.0569, "latency_ms": 8.0, "latency_ms_min": 7.5, "latency_ms_max": 9.0,
         "floor_ms": 4.6, "fraction_of_floor": 0.58, "throughput_pairs_s": 120.0,
         "throughput_batch": 64, "peak_rss_mb": 700.0, "matmul_gflops": 206.0,
         "max_abs_diff": 2e-7},
        {"config": "ppo-256", "engine": "torch", "params": 2_965_254, "latency_ms": 20.0,
         "train_samples_s": 40.0, "train_batch": 32},
        {"config": "deepvo", "model": "deepvo", "whole_image": True, "engine": "torch",
         "params": 493_569_782, "latency_ms": 800.0},
        {"config": "deepvo", "whole_image": True, "engine": "onnx", "params": 493_569_782,
         "error": "out of memory"},
        {"config": "classical", "whole_image": True, "engine": "opencv", "params": 0, "latency_ms": 40.0,
         "frames": "KITTI 00 1241x376"},
        {"config": "preprocess", "engine": "opencv", "workers": 2, "frames_s": 150.0,
         "frames": 240, "source": "KITTI 00 webp"},
        {"config": "synth", "engine": "numpy", "workers": 1, "error": "not available"},
    ]
    text = format_table(rows)
    assert "2.97M" in text and "493.57M" in text and "120.0 @64" in text and "40.0 @32" in text
    assert "deepvo (torch) / ppo-256 (onnx) batch-1 latency: 100.0x" in text
    assert "classical (opencv) / ppo-256 (onnx) batch-1 latency: 5.0x" in text
    assert "deepvo (onnx): out of memory" in text
    assert "max |onnx - torch| = 2.0e-07" in text
    assert "150.0" in text and "synth: not available" in text
    assert "ppo-256 (onnx) / " not in text  # RAM-VO is what the baselines are compared with
    header, rule = text.splitlines()[:2]
    assert header.split()[:3] == ["config", "engine", "params"] and set(rule) == {"-", " "}


def test_pipeline_rows_time_each_geometry_with_its_stages(tmp_path: Path):
    from ramvo.bench.pipeline import bench_pipeline

    rows = bench_pipeline(BenchOptions(threads=1, kitti_root=str(tmp_path)), frames=12)
    assert [r["geometry"] for r in rows] == ["learned", "epipolar", "epipolar-ground"]
    assert [set(r["cpu_ms"]) for r in rows] == [
        {"decode", "preprocess", "forward", "write"}, {"decode", "preprocess", "forward", "write", "track"},
        {"decode", "preprocess", "forward", "write", "track", "ground"}]
    assert all(r["frames_s"] > 0 and r["frames"] == 12 and r["source"].startswith("generated") for r in rows)
    assert rows[2]["cpu_bound_frames_s"] < rows[1]["cpu_bound_frames_s"] < rows[0]["cpu_bound_frames_s"]
