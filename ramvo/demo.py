"""The end-to-end demo: synthetic data -> train -> predict -> evaluate -> plots.

Runs on a CPU laptop with no download: it synthesizes a small KITTI-format
dataset (four training sequences, one held-out test sequence) through KITTI's
camera resized to the size the model reads (300x90 for ``demo``), trains the
``demo`` config, predicts the held-out sequence, and compares it with the
constant-motion baseline (the mean training step straight ahead).
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .baselines.constant import constant_motion, mean_step_length
from .configs import get_config
from .data.camera import KITTI_CAMERA
from .data.kitti import read_sequence
from .data.preprocess import load_gray, preprocess
from .errors import ConfigError
from .fileio import check_output_dir, read_json, write_json
from .geometry import rebase
from .metrics import evaluate
from .plots.glimpses import plot_glimpses, plot_heatmap
from .plots.trajectories import plot_trajectories
from .predict import Odometry
from .synth import synthesize
from .train.trainer import TrainOptions, train
from .trajectory import write_kitti

log = logging.getLogger(__name__)

TRAIN_SEQUENCES = ("00", "01", "02", "03")
"""The synthetic streets the demo trains on."""
TEST_SEQUENCE = "04"
"""The held-out street (the highest-numbered, so the ``synthetic`` split validates on it)."""


@dataclass
class DemoResult:
    out: Path
    ramvo: dict[str, Any]
    constant: dict[str, Any]
    beats_constant: bool
    seconds: float


def _fmt(v: float | None, digits: int = 2) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def run_demo(
    out: str | Path,
    frames: int = 150,
    epochs: int | None = None,
    seed: int = 0,
    overrides: tuple[str, ...] = (),
    progress: bool = True,
) -> DemoResult:
    """Run the whole demo in ``out``; see the module docstring."""
    t0 = time.monotonic()
    stamps = [("start", t0)]
    cfg = get_config("demo", list(overrides))  # a bad --set or --epochs fails before any work
    if epochs is not None and epochs < 1:
        raise ConfigError(f"--epochs {epochs} must be at least 1")
    out = check_output_dir(out, "demo folder")
    data = out / "data"
    train_names, test_name = list(TRAIN_SEQUENCES), TEST_SEQUENCE
    camera = KITTI_CAMERA.resized(cfg.width, cfg.height)
    log.info("[1/4] synthesizing %d frames x %d sequences at %dx%d in %s", frames, len(train_names) + 1,
             camera.width, camera.height, data)
    marker = {"seed": seed, "frames": frames, "sequences": train_names + [test_name], "size": list(camera.size)}
    if _synthesized(data, marker):
        log.info("      reusing the synthetic data already in %s", data)
    else:
        synthesize(data, train_names + [test_name], frames, seed=seed, workers=2, progress=progress, camera=camera)
        write_json(data / "demo-synth.json", marker)
    stamps.append(("synthesis", time.monotonic()))

    run = out / f"run-{cfg.config_hash()}-{epochs or cfg.epochs}ep"
    log.info("[2/4] training config %r on sequences %s (%s)", cfg.name, " ".join(train_names), run)
    resume = (run / "checkpoints" / "last.pt").exists()
    with _torch_threads(1):
        result = train(
            cfg,
            TrainOptions(data=data, split="synthetic", out=run, epochs=epochs, resume=resume,
                         cache_dir=out / "cache", progress=progress, device="cpu"),
        )
        stamps.append(("training", time.monotonic()))  # the caches of preprocessed frames included

        # the final weights, not the best validated ones: the trainer validates on the
        # held-out sequence, so choosing by it would make the figures validation figures
        log.info("[3/4] predicting held-out sequence %s with the final weights", test_name)
        vo = Odometry.from_checkpoint(result.last_checkpoint)
        seq = read_sequence(data, test_name)
        pred = vo.predict(seq.frames, batch_size=16, progress=progress, total=len(seq.frames))
    (out / "pred").mkdir(exist_ok=True)
    write_kitti(out / "pred" / f"{test_name}.txt", pred.poses)
    stamps.append(("prediction", time.monotonic()))

    log.info("[4/4] evaluating against ground truth and constant motion")
    gt = seq.poses
    assert gt is not None
    gt = rebase(gt)
    train_poses = [read_sequence(data, n).poses for n in train_names]
    const = constant_motion(len(gt), mean_step_length([p for p in train_poses if p is not None]))
    write_kitti(out / "pred" / f"{test_name}_constant.txt", const)
    r_model = evaluate(gt, pred.poses).to_dict()
    r_const = evaluate(gt, const).to_dict()

    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    plot_trajectories(gt, {"RAM-VO": pred.poses, "constant motion": const}, plots / "trajectory.png",
                      title=f"synthetic sequence {test_name} (held out)")
    if pred.locations is not None:
        first = preprocess(load_gray(seq.frames[0]), vo.settings)  # as the model sees it
        zoom = max(1, round(1000 / cfg.width))  # a small input is drawn enlarged
        shown = np.kron(first, np.ones((zoom, zoom), dtype=first.dtype))
        plot_glimpses(shown, pred.locations[0], plots / "glimpses.png", patch=cfg.patch * zoom,
                      scales=cfg.scales, title=f"{cfg.glimpses} glimpses on frame 0 of sequence {test_name}")
        plot_heatmap(pred.locations, cfg.height, cfg.width, plots / "heatmap.png", background=first)
    stamps.append(("evaluation and plots", time.monotonic()))

    beats = _beats(r_model, r_const)
    phases = {name: round(t - before, 1) for (name, t), (_, before) in zip(stamps[1:], stamps)}
    log.info("seconds: %s", ", ".join(f"{name} {s:.0f}" for name, s in phases.items()))
    summary = {"ramvo": r_model, "constant_motion": r_const, "beats_constant_motion": beats,
               "config": cfg.to_dict(), "frames": frames, "seconds": time.monotonic() - t0,
               "phase_seconds": phases}
    write_json(out / "results.json", summary)
    return DemoResult(out, r_model, r_const, beats, time.monotonic() - t0)


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """Run torch on ``n`` threads, then restore the previous count.

    On a CPU shared with other jobs, torch threads that wait on each other made the demo's
    small training steps many times slower than a single thread.
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _synthesized(data: Path, marker: dict[str, Any]) -> bool:
    """True when ``data`` already holds the demo's sequences made with the same seed, length and
    frame size (synthesis is deterministic, so rendering again would write the same files)."""
    if read_json(data / "demo-synth.json") != marker:
        return False
    frames = marker["frames"]
    for name in marker["sequences"]:
        poses = data / "poses" / f"{name}.txt"
        images = data / "sequences" / name / "image_0"
        if not poses.exists() or not images.is_dir():
            return False
        if sum(1 for _ in images.glob("*.png")) != frames or len(poses.read_text().splitlines()) != frames:
            return False
    return True


def _has_drift(model: dict[str, Any], const: dict[str, Any]) -> bool:
    """Whether t_rel and r_rel are defined (the sequence is long enough for their segments)."""
    return model.get("t_rel") is not None and const.get("t_rel") is not None


def _beats(model: dict[str, Any], const: dict[str, Any]) -> bool:
    """Better in t_rel, r_rel and rotation RPE; without t_rel and r_rel, in rotation RPE.

    Translation RPE is reported, not required: the demo's short training reads speed only at
    constant motion's level (docs/reference.md#the-demo: 3 of seeds 0-4 ahead, on average level).
    """
    if model["rpe_rot"] >= const["rpe_rot"]:
        return False
    if _has_drift(model, const):
        return model["t_rel"] < const["t_rel"] and model["r_rel"] < const["r_rel"]
    return True


def format_demo(res: DemoResult) -> str:
    rows = [("RAM-VO (demo config)", res.ramvo), ("constant motion", res.constant)]
    lines = [
        f"{'held-out synthetic sequence':<24} {'t_rel %':>8} {'r_rel deg/100m':>15} {'ATE m':>7} "
        f"{'RPE m':>7} {'RPE deg':>8}",
    ]
    for name, r in rows:
        lines.append(
            f"{name:<24} {_fmt(r.get('t_rel')):>8} {_fmt(r.get('r_rel')):>15} {_fmt(r.get('ate')):>7} "
            f"{_fmt(r.get('rpe_trans'), 3):>7} {_fmt(r.get('rpe_rot'), 3):>8}"
        )
    verdict = "beats" if res.beats_constant else "does NOT beat"
    metrics = "t_rel, r_rel and RPE deg" if _has_drift(res.ramvo, res.constant) else "RPE deg"
    lines.append(f"RAM-VO {verdict} constant motion in {metrics} "
                 f"({res.seconds / 60:.1f} min; plots in {res.out / 'plots'})")
    return "\n".join(lines)


__all__ = ["run_demo", "format_demo", "DemoResult"]
