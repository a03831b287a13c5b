"""Calibration of the regressor's output on drives the model was not trained on.

A regressor whose signal is weak against its noise shrinks what is small: on a drive it
has never seen, RAM-VO reads gentle curves at a fraction of their rate. A
:class:`Calibration` is a per-component gain (and optionally an offset) on the predicted
motion ``(roll, pitch, yaw, x, y, z)`` of every frame pair, fitted by least squares of the
true motion on the predicted one over drives with ground truth that the model did **not**
train on (its validation drives, or in a leave-one-out harness the other folds' held-out
drives: :func:`nested_calibrations`). It is folded into the checkpoint's target statistics
(:func:`calibrate_checkpoint`): ``a * (z * std + mean) + b = z * (a * std) + (a * mean + b)``,
so every engine (torch, ONNX, the epipolar engine's fallbacks) predicts calibrated motion with
no change to the prediction path, and the checkpoint records what was fitted on what.

    ramvo calibrate --checkpoint CKPT --data ROOT --sequences 00 02 05 --out calibrated.pt
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .checkpoint import INFERENCE_KEYS, load_checkpoint, save_checkpoint
from .data.kitti import read_sequence
from .data.splits import get_split
from .data.targets import TARGET_NAMES, TargetStats
from .errors import CheckpointError, DataError
from .geometry import integrate, pose_to_vector, relative_poses, vector_to_pose
from .predict import Odometry
from .sources import sequence_camera

__all__ = ["AXES", "MIN_GAIN", "Calibration", "fit_calibration", "nested_calibrations", "calibrate_checkpoint", "predict_drives", "trained_on"]

#: The components a calibration may adjust, by name.
AXES: dict[str, tuple[int, ...]] = {"rotation": (0, 1, 2), "yaw": (2,), "all": (0, 1, 2, 3, 4, 5)}
#: A fitted gain below this means the component does not follow the truth at all: refused.
MIN_GAIN = 0.1


@dataclass(frozen=True)
class Calibration:
    """``motion' = gain * motion + offset`` per component of ``(roll, pitch, yaw, x, y, z)``."""

    gain: np.ndarray = field(default_factory=lambda: np.ones(6))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    fitted_on: tuple[str, ...] = ()
    pairs: int = 0

    def __post_init__(self) -> None:
        gain, offset = np.asarray(self.gain, np.float64).reshape(-1), np.asarray(self.offset, np.float64).reshape(-1)
        if gain.shape != (6,) or offset.shape != (6,) or not (np.isfinite(gain).all() and np.isfinite(offset).all()):
            raise DataError("a calibration needs 6 finite gains and 6 finite offsets")
        if np.any(gain <= 0):
            raise DataError("a calibration's gains must be positive")
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "offset", offset)

    def apply(self, vectors: np.ndarray) -> np.ndarray:
        """Calibrated motion vectors ``[..., 6]``."""
        return np.asarray(vectors, np.float64) * self.gain + self.offset

    def apply_trajectory(self, poses: np.ndarray) -> np.ndarray:
        """A predicted trajectory ``[N, 4, 4]`` with each pair's motion calibrated (from its first pose)."""
        poses = np.asarray(poses, np.float64)
        return integrate(vector_to_pose(self.apply(pose_to_vector(relative_poses(poses)))), poses[0])

    def fold_into(self, stats: TargetStats) -> TargetStats:
        """Target statistics whose denormalisation gives the calibrated motion."""
        return TargetStats(stats.mean * self.gain + self.offset, stats.std * self.gain)

    def to_dict(self) -> dict[str, Any]:
        return {"gain": self.gain.tolist(), "offset": self.offset.tolist(), "fitted_on": list(self.fitted_on),
                "pairs": int(self.pairs)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Calibration":
        return cls(np.asarray(d["gain"]), np.asarray(d["offset"]), tuple(d.get("fitted_on", ())),
                   int(d.get("pairs", 0)))

    def describe(self) -> str:
        parts = [f"{n} x{g:.3f}" + (f" {o:+.2e}" if o else "")
                 for n, g, o in zip(TARGET_NAMES, self.gain, self.offset) if g != 1.0 or o != 0.0]
        return ", ".join(parts) or "identity"


def _motion(poses: np.ndarray) -> np.ndarray:
    return pose_to_vector(relative_poses(np.asarray(poses, np.float64)))


def fit_calibration(truths: Mapping[str, np.ndarray], preds: Mapping[str, np.ndarray], axes: str = "rotation",
                    offset: bool = False) -> Calibration:
    """Least squares of the true on the predicted motion per component in ``AXES[axes]``, over
    every frame pair of the drives ``truths[name]`` / ``preds[name]`` (poses ``[N, 4, 4]``; a
    prediction shorter than its truth pairs with the truth's first frames)."""
    if axes not in AXES:
        raise DataError(f"unknown calibration axes {axes!r}; choose one of {', '.join(AXES)}")
    missing = sorted(set(truths) ^ set(preds))
    if missing or not truths:
        raise DataError(f"a calibration needs a prediction and a ground truth for every drive; "
                        f"{'unpaired: ' + ', '.join(missing) if missing else 'none given'}")
    xs, ys = [], []
    for name in sorted(truths):
        t, p = _motion(truths[name]), _motion(preds[name])
        n = min(len(t), len(p))
        if n < 2:
            raise DataError(f"drive {name}: fewer than 2 frame pairs to calibrate on")
        xs.append(p[:n])
        ys.append(t[:n])
    x, y = np.concatenate(xs), np.concatenate(ys)
    gain, off = np.ones(6), np.zeros(6)
    for k in AXES[axes]:
        if offset:
            a, b = np.linalg.lstsq(np.stack([x[:, k], np.ones(len(x))], 1), y[:, k], rcond=None)[0]
        else:
            a, b = float(x[:, k] @ y[:, k] / max(float(x[:, k] @ x[:, k]), 1e-300)), 0.0
        if not a >= MIN_GAIN:
            raise DataError(f"the predicted {TARGET_NAMES[k]} does not follow the truth on "
                            f"{', '.join(sorted(truths))} (gain {a:.3f}); calibrate on drives where the model works, "
                            "or leave that component out (--axes)")
        gain[k], off[k] = a, b
    return Calibration(gain, off, tuple(sorted(truths)), len(x))


def nested_calibrations(truths: Mapping[str, np.ndarray], preds: Mapping[str, np.ndarray], axes: str = "rotation",
                        offset: bool = False) -> dict[str, Calibration]:
    """For each held-out drive of a leave-one-out harness (``preds[XX]``: the prediction of the
    fold that left XX out), the calibration fitted on the **other** folds' held-out drives only."""
    return {d: fit_calibration({o: truths[o] for o in truths if o != d}, {o: preds[o] for o in preds if o != d},
                               axes, offset) for d in sorted(truths)}


def calibrate_checkpoint(src: str | Path, dst: str | Path, calibration: Calibration) -> Path:
    """Write ``dst``: the inference part of ``src`` with ``calibration`` folded into its target
    statistics and recorded (with the statistics before) under ``calibration``. A checkpoint
    already calibrated is refused: calibrate the original."""
    state = load_checkpoint(src)
    if "calibration" in state:
        raise CheckpointError(f"{src} is already calibrated ({Calibration.from_dict(state['calibration']).describe()}); "
                              "calibrate the checkpoint it was made from")
    out = {k: state[k] for k in INFERENCE_KEYS if k in state}
    stats = TargetStats.from_dict(state["target_stats"])
    out["target_stats"] = calibration.fold_into(stats).to_dict()
    out["calibration"] = {**calibration.to_dict(), "target_stats_before": stats.to_dict()}
    return save_checkpoint(dst, out)


def trained_on(checkpoint: str | Path) -> list[str]:
    """The drives a checkpoint's training split names (empty when the split is derived from its
    folder, e.g. ``synthetic``, or unknown)."""
    state = load_checkpoint(checkpoint)
    try:
        return list(get_split(str(state.get("split", ""))).train) if state.get("split") else []
    except DataError:
        return []


def predict_drives(checkpoint: str | Path, data: str | Path, drives: Sequence[str],
                   max_frames: int | None = None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(truths, preds)``: the ground truth of each drive of the KITTI-layout ``data`` and the
    checkpoint's prediction of it (each drive's own camera from its ``calib.txt``)."""
    truths, preds = {}, {}
    for drive in drives:
        seq = read_sequence(data, drive)
        if seq.poses is None:
            raise DataError(f"drive {drive} has no ground truth in {Path(data) / 'poses'}: a calibration needs "
                            "the true motion of its drives")
        frames = seq.frames[:max_frames]
        camera = sequence_camera(seq)
        vo = Odometry.from_checkpoint(checkpoint, camera=camera)
        truths[drive] = seq.poses[: len(frames)]
        preds[drive] = vo.predict(frames).poses
    return truths, preds
