"""Frames in, files out: the one entry of ``ramvo predict``, callable from a script.

::

    from ramvo.pipeline import PredictOptions, run_predict
    summary = run_predict(PredictOptions(checkpoint="kitti-subset", images="frames/", out="traj.txt"))
    print(summary.message)

:func:`run_predict` checks everything it can before the (slow) model load: the outputs,
the numbers, the frames (all of an image folder's sizes, from their headers), the
calibration. It then opens the model with the chosen engine (:func:`open_odometry`),
predicts, and writes the trajectory (KITTI or TUM, the TUM stamps from ``times.txt``
beside the frames when there is one) and the optional glimpse, uncertainty and per-pair
files. The CLI only parses arguments and prints :attr:`PredictSummary.notes`.

The frames' camera is, in order: ``calib`` (a file), the ``calib.txt`` beside the frames,
and for the epipolar engine the model's own camera when the frames have its size (said in
the notes). Without any, the learned engine resizes the frames (with a warning) and the
epipolar engine refuses, naming ``--calib``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from .data.camera import Camera, read_camera, same_size
from .device import resolve_device
from .epipolar import SCALES, EpipolarOdometry, EpipolarPrediction, EpipolarSettings
from .errors import DataError, PredictError
from .export import OnnxOdometry
from .fileio import check_distinct, check_output_path
from .ground import CAMERA_HEIGHT, GroundSettings
from .outputs import tum_stamps, write_glimpses, write_pairs, write_sigma
from .predict import Odometry, Prediction, resolve_checkpoint
from .prior import check_prior
from .sources import FrameSource, frames_error, open_frames
from .trajectory import save_trajectory

log = logging.getLogger(__name__)

__all__ = ["ENGINES", "GEOMETRIES", "PredictOptions", "PredictSummary", "open_odometry", "run_predict",
           "frames_camera"]

#: Inference engines: eager PyTorch, onnxruntime on the exported graph (CPU; the same poses to
#: 1e-4), or auto: onnxruntime on the CPU for sequences long enough to repay its export.
ENGINES = ("auto", "torch", "onnx")
#: ``auto`` takes onnxruntime for more frames than this (or a video that does not say how many).
#: Measured on a 2-core AMD EPYC (07, 160 frames): onnx ran 45.4 -> 66.2 frames/s end to end
#: (``ramvo bench --pipeline``), 6.9 ms a frame less, but the whole command took 2.2 s longer
#: (10.2 against 8.0 s), so its export costs about 3.3 s: it pays from about 480 frames.
AUTO_ONNX_FRAMES = 500
#: Where rotation and translation direction come from: the learned model alone, or the
#: essential matrix of KLT tracks with the learned model's step length (:mod:`ramvo.epipolar`).
GEOMETRIES = ("learned", "epipolar")


@dataclass
class PredictOptions:
    """What ``ramvo predict`` takes (its flags, one field each)."""

    checkpoint: str
    """A ``.pt`` file from ``ramvo train``, or a bundled name (``kitti-subset``)."""
    out: str
    """The trajectory file to write."""
    images: str | None = None
    """An image folder (or a KITTI sequence folder); exactly one of ``images`` and ``video``."""
    video: str | None = None
    calib: str | None = None
    """The frames' calibration file (KITTI ``calib.txt`` or ``fx fy cx cy``)."""
    fps: float | None = None
    """The frames' rate (default: a video's own, or that of ``times.txt`` beside the frames)."""
    format: str = "kitti"
    geometry: str = "learned"
    scale: str = "pair"
    """The epipolar engine's step lengths (:data:`ramvo.epipolar.SCALES`)."""
    camera_height: float | None = None
    """Metres from the camera down to the road, for ``scale="ground"`` (default
    :data:`ramvo.ground.CAMERA_HEIGHT`, KITTI's 1.65)."""
    prior: str = "none"
    """The motion prior on RAM-VO's pairs (:data:`ramvo.prior.PRIORS`; ``"planar"``: roll and pitch
    set to zero, for a camera on a car)."""
    glimpses_out: str | None = None
    sigma_out: str | None = None
    pairs_out: str | None = None
    """The epipolar engine's per-pair record (CSV: geometry used, tracks, inliers, step length, and
    with ``scale="ground"`` whether the step came from the road plane)."""
    batch_size: int = 8
    rollouts: int | None = None
    seed: int | None = None
    engine: str = "auto"
    device: str = "cpu"
    progress: bool = True
    threads: int | None = None
    """Threads of the model's forward pass; default: one less than the CPU cores (at least 1),
    leaving a core to the threads that decode, preprocess and track the next frames (more
    threads than free cores make PyTorch's thread pool wait on itself)."""


@dataclass
class PredictSummary:
    """What :func:`run_predict` did."""

    prediction: Prediction
    out: Path
    notes: list[str] = field(default_factory=list)
    """Lines for the user (calibration used, frames kept, fallbacks), in order."""
    message: str = ""
    """The closing line (poses written where)."""


def _check_options(o: PredictOptions) -> None:
    resolve_device(o.device, PredictError)
    if o.batch_size < 1:
        raise PredictError("--batch-size must be at least 1")
    if o.rollouts is not None and not 0 <= o.rollouts <= 1024:
        raise PredictError(f"--rollouts must be between 0 and 1024 (got {o.rollouts})")
    if o.seed is not None and o.seed < 0:
        raise PredictError(f"--seed must be at least 0 (got {o.seed})")
    if o.fps is not None and not 0 < o.fps < float("inf"):
        raise PredictError(f"--fps must be a positive number of frames per second (got {o.fps})")
    if o.engine not in ENGINES:
        raise PredictError(f"unknown engine {o.engine!r}; choose one of {', '.join(ENGINES)}")
    if o.geometry not in GEOMETRIES:
        raise PredictError(f"unknown geometry {o.geometry!r}; choose one of {', '.join(GEOMETRIES)}")
    if o.scale not in SCALES:
        raise PredictError(f"unknown scale {o.scale!r}; choose one of {', '.join(SCALES)}")
    check_prior(o.prior)
    if o.scale != "pair" and o.geometry != "epipolar":
        raise PredictError(f"--scale {o.scale} sets the epipolar engine's step lengths; add --geometry epipolar")
    if o.camera_height is not None and o.scale != "ground":
        raise PredictError("--camera-height is the road plane's; add --scale ground (and --geometry epipolar)")
    if o.camera_height is not None and not 0 < o.camera_height < float("inf"):
        raise PredictError(f"--camera-height must be a positive number of metres (got {o.camera_height})")
    if o.pairs_out is not None and o.geometry != "epipolar":
        raise PredictError("--pairs-out records the epipolar engine's pairs; add --geometry epipolar")
    if o.threads is not None and o.threads < 1:
        raise PredictError(f"--threads must be at least 1 (got {o.threads})")
    if o.format not in ("kitti", "tum"):
        raise PredictError(f"unknown trajectory format {o.format!r}; choose kitti or tum")


def frames_camera(source: FrameSource, calib: str | os.PathLike[str] | None) -> tuple[Camera | None, str]:
    """The frames' camera from ``calib`` or the ``calib.txt`` beside them (None: neither), and a
    note saying which."""
    path = Path(calib) if calib is not None else source.calib_path
    if path is None:
        return None, ""
    camera = read_camera(path, source.size)
    where = "--calib" if calib is not None else "beside the frames"
    return camera, f"calibration {path} ({where}): {camera.describe()}"


def choose_engine(engine: str, device: str, frames: int | None) -> str:
    """The engine ``auto`` stands for: onnxruntime on the CPU for more than
    :data:`AUTO_ONNX_FRAMES` frames (or an unknown count), else PyTorch."""
    if engine != "auto":
        return engine
    if device != "cpu":
        return "torch"
    return "onnx" if frames is None or frames > AUTO_ONNX_FRAMES else "torch"


def model_threads() -> int:
    """The default threads of the forward pass: the cores this process may use, less one."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cores = os.cpu_count() or 1
    return max(1, cores - 1)


def open_odometry(checkpoint: str | os.PathLike[str], engine: str = "torch", device: str = "cpu",
                  rollouts: int | None = None, seed: int | None = None,
                  camera: Camera | None = None) -> Odometry:
    """The learned model of ``checkpoint`` on ``engine`` ("torch" or "onnx")."""
    if engine == "onnx":
        return OnnxOdometry.from_checkpoint(checkpoint, device=device, rollouts=rollouts, seed=seed, camera=camera)
    return Odometry.from_checkpoint(checkpoint, device=device, rollouts=rollouts, seed=seed, camera=camera)


def run_predict(o: PredictOptions) -> PredictSummary:
    """Predict the trajectory of ``o``'s frames and write ``o``'s files (see the module docstring)."""
    _check_options(o)
    out = check_output_path(o.out, "trajectory")
    gl = check_output_path(o.glimpses_out, "glimpse file") if o.glimpses_out else None
    sig = check_output_path(o.sigma_out, "uncertainty file") if o.sigma_out else None
    pairs = check_output_path(o.pairs_out, "pair file") if o.pairs_out else None
    try:
        source = open_frames(images=o.images, video=o.video, check_sizes=False)
        checkpoint = resolve_checkpoint(o.checkpoint)
        check_distinct({"trajectory": out, "glimpse file": gl, "uncertainty file": sig, "pair file": pairs},
                       {"checkpoint": checkpoint if checkpoint.is_file() else None, "input frame": source.files,
                        "video": o.video, "calibration file": o.calib})
        source.check_sizes()
    except DataError as exc:
        raise PredictError(str(exc)) from None
    notes: list[str] = []
    camera, note = frames_camera(source, o.calib)
    if note:
        notes.append(note)
    fps = o.fps if o.fps is not None else source.fps

    torch.set_num_threads(o.threads or model_threads())
    vo = open_odometry(o.checkpoint, choose_engine(o.engine, o.device, source.total), o.device, o.rollouts,
                       o.seed, camera)
    if sig is not None and not vo.has_uncertainty:
        raise PredictError(f"--sigma-out: the model of {o.checkpoint} predicts no uncertainty "
                           "(train a config with uncertainty=true, e.g. espvo-small)")
    vo.prior = o.prior
    if o.prior != "none":
        notes.append(f"motion prior {o.prior}: the roll and pitch of RAM-VO's pairs set to zero")
    engine: Any = vo
    if o.geometry == "epipolar":
        if camera is None:
            if not same_size(source.size, vo.model_camera):
                raise PredictError(
                    f"the epipolar engine needs the frames' intrinsics: {source.path} has no calib.txt beside it "
                    f"and its {source.size[0]}x{source.size[1]} frames are not of {vo.model_camera_text()}; "
                    "give --calib FILE (a KITTI calib.txt or one line 'fx fy cx cy')")
            camera = vo.model_camera
            notes.append(f"no calibration given: the frames have the size of {vo.model_camera_text()}, "
                         "which the epipolar engine uses")
        height = CAMERA_HEIGHT if o.camera_height is None else o.camera_height
        engine = EpipolarOdometry(vo, camera, EpipolarSettings(
            scale=o.scale, ground=GroundSettings(camera_height=height)))
    try:
        pred = engine.predict(source, batch_size=o.batch_size, progress=o.progress, total=source.total, fps=fps)
    except (DataError, PredictError) as exc:
        raise frames_error(source, exc) from None
    if source.short:
        notes.append(f"warning: video {source.path} announces {source.total} frames but only "
                     f"{source.decoded} could be decoded (a truncated or damaged file?)")

    assert pred.indices is not None
    stamps = None
    if o.format == "tum":
        # the frames' own times, unless --fps says another rate
        stamps = tum_stamps(pred.indices, source.times if o.fps is None else None, fps or vo.model_fps)
    save_trajectory(out, pred.poses, o.format, timestamps=stamps)
    if gl is not None and pred.locations is not None:
        write_glimpses(gl, pred.locations, vo.config.height, vo.config.width)
    if sig is not None and pred.sigma is not None:
        write_sigma(sig, pred.sigma)
    if isinstance(pred, EpipolarPrediction):
        if pairs is not None:
            columns = {"geometric": pred.geometric.astype(int).tolist(), "tracks": pred.tracks.tolist(),
                       "inliers": pred.inliers.tolist(), "step_m": pred.steps.tolist()}
            if o.scale == "ground":
                columns["ground"] = pred.ground.astype(int).tolist()
            write_pairs(pairs, columns)
        reasons = ", ".join(f"{n} {r}" for r, n in sorted(pred.reasons.items()))
        notes.append(f"epipolar geometry on {int(pred.geometric.sum())} of {len(pred.geometric)} pairs"
                     + (f"; RAM-VO's rotation and direction on the other {pred.fallbacks} ({reasons})"
                        if pred.fallbacks else ""))
        if o.scale == "ground":
            missed = len(pred.ground) - int(pred.ground.sum())
            why = ", ".join(f"{n} {r}" for r, n in sorted(pred.ground_reasons.items()))
            notes.append(f"step lengths from the road plane {height:g} m below the camera "
                         f"(--camera-height) on {int(pred.ground.sum())} of {len(pred.ground)} pairs"
                         + (f"; RAM-VO's on the other {missed} ({why})" if missed else ""))
    k = int(pred.indices[1] - pred.indices[0])
    kept = f" (1 frame in {k} kept: pose i is frame {k}i)" if k > 1 else ""
    return PredictSummary(pred, out, notes, f"{len(pred.poses)} poses written to {out}{kept}")
