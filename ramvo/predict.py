"""Prediction: frames in, an absolute trajectory out.

:class:`Odometry` wraps a trained checkpoint with the training statistics it
was saved with (image z-score, target normalisation) and the preprocessing
settings, so that any frames (an image folder, a video, a live camera) are
treated exactly like the training data::

    from ramvo import Odometry
    vo = Odometry.from_pretrained("kitti-subset")
    poses = vo.predict(frames)          # [N, 4, 4], poses[0] = identity
    for frame in camera:                # streaming
        pose = vo.step(frame)           # current camera-to-world pose

N frames give N poses; the first is the identity. The model predicts as it was
trained (:meth:`ramvo.model.ramvo.RamVO.infer`): the poses of ``predict_rollouts``
sampled rollouts averaged, with draws fixed by ``predict_seed``, so predictions
are repeatable.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import torch

from .checkpoint import load_checkpoint
from .configs import RamvoConfig
from .data.preprocess import (
    ImageStats,
    PreprocessSettings,
    normalize,
    preprocess,
    to_gray,
)
from .data.targets import TargetStats
from .device import resolve_device
from .errors import CheckpointError, PredictError
from .geometry import integrate, vector_to_pose
from .model.factory import build_model
from .model.inference import fused, has_uncertainty_head, infer_batch
from .progress import progress_bar

log = logging.getLogger(__name__)

#: Checkpoints shipped inside the package (``ramvo/weights/NAME.pt``).
PRETRAINED = ("kitti-subset",)


def pretrained_path(name: str) -> Path:
    """Path of a bundled checkpoint; a clear error for unknown names."""
    if name not in PRETRAINED:
        raise CheckpointError(f"unknown pretrained model {name!r}; available: {', '.join(PRETRAINED)}")
    path = Path(str(resources.files("ramvo") / "weights" / f"{name}.pt"))
    if not path.exists():
        raise CheckpointError(f"the bundled weights {name!r} are missing from this install ({path})")
    return path


def resolve_checkpoint(spec: str | os.PathLike[str]) -> Path:
    """A bundled name (``kitti-subset``) or a path to a ``.pt`` file."""
    s = str(spec)
    if s in PRETRAINED:
        return pretrained_path(s)
    return Path(s)


@dataclass
class Prediction:
    """Output of :meth:`Odometry.predict`.

    poses: ``[N, 4, 4]`` absolute camera-to-world poses, ``poses[0] = I``.
    relative: ``[N-1, 6]`` (roll, pitch, yaw, x, y, z) between consecutive frames.
    locations: ``[N-1, T, 2]`` glimpse locations in [-1, 1] (x, y), or None.
    sigma: ``[N-1, 6]`` predicted standard deviation of each component of
    ``relative`` (same units), from a model with an uncertainty head (ESP-VO,
    ``uncertainty=true``); None for the others.
    """

    poses: np.ndarray
    relative: np.ndarray
    locations: np.ndarray | None
    sigma: np.ndarray | None = None


class Odometry:
    """A trained RAM-VO model ready to turn frames into poses."""

    def __init__(
        self,
        model: torch.nn.Module,
        config: RamvoConfig,
        image_stats: ImageStats,
        target_stats: TargetStats,
        settings: PreprocessSettings | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        device = resolve_device(device, PredictError)
        # an inference copy with the coarse glimpse encoders fused (same outputs, fewer calls)
        self.model = fused(model.to(device)).eval()
        self.config = config
        self.image_stats = image_stats
        self.target_stats = target_stats
        self.settings = settings or PreprocessSettings(width=config.width, height=config.height)
        self.device = torch.device(device)
        self.reset()

    # ------------------------------------------------------------------ load
    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], device: str = "cpu", rollouts: int | None = None,
                        seed: int | None = None) -> "Odometry":
        """Load a checkpoint (a path or a bundled name); ``rollouts`` and ``seed`` replace its
        ``predict_rollouts`` and ``predict_seed`` (how :meth:`predict` samples the policy)."""
        resolve_device(device, PredictError)  # before the (slow) load
        path = resolve_checkpoint(path)
        state = load_checkpoint(path)
        try:
            config = RamvoConfig.from_dict(state["config"])
        except Exception as exc:  # noqa: BLE001 - any config problem is a bad checkpoint
            raise CheckpointError(f"checkpoint {path} holds an invalid config: {exc}") from None
        changes = {k: v for k, v in (("predict_rollouts", rollouts), ("predict_seed", seed)) if v is not None}
        if changes:
            try:
                config = config.replace(**changes)
            except Exception as exc:  # noqa: BLE001 - a ConfigError names the value
                raise PredictError(str(exc)) from None
        model = build_model(config)
        try:
            model.load_state_dict(state["model"], strict=True)
        except RuntimeError as exc:
            first = str(exc).splitlines()
            detail = first[1].strip() if len(first) > 1 else first[0]
            raise CheckpointError(
                f"checkpoint {path}: weights do not match its config {config.name!r} ({detail})"
            ) from None
        settings = None
        if "preprocess" in state:
            settings = PreprocessSettings.from_dict(state["preprocess"])
        return cls(
            model,
            config,
            ImageStats.from_dict(state["image_stats"]),
            TargetStats.from_dict(state["target_stats"]),
            settings,
            device,
        )

    @classmethod
    def from_pretrained(cls, name: str = "kitti-subset", device: str = "cpu", rollouts: int | None = None,
                        seed: int | None = None) -> "Odometry":
        return cls.from_checkpoint(pretrained_path(name), device, rollouts, seed)

    # ------------------------------------------------------------- internals
    def _prepare(self, frame: np.ndarray | str | os.PathLike[str], index: int) -> np.ndarray:
        where = str(frame) if isinstance(frame, (str, os.PathLike)) else f"#{index}"
        gray = to_gray(frame, where)
        if self._shape is None:
            self._shape = gray.shape
        elif gray.shape != self._shape:
            raise PredictError(
                f"frame {where} is {gray.shape[1]}x{gray.shape[0]} but the first frame was "
                f"{self._shape[1]}x{self._shape[0]}; all frames of a sequence must have one size"
            )
        return normalize(preprocess(gray, self.settings), self.image_stats)

    @property
    def has_uncertainty(self) -> bool:
        """Whether the model predicts the variance of its poses (ESP-VO's head)."""
        return has_uncertainty_head(self.model)

    @torch.no_grad()
    def _run(self, pairs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Relative vectors ``[B, 6]``, glimpse locations ``[B, T, 2]`` (or None) and
        predicted stds ``[B, 6]`` (or None) of a batch of preprocessed pairs."""
        out, log_var = infer_batch(self.model, torch.from_numpy(np.stack(pairs)).to(self.device))
        sigma = self.target_stats.std_from_log_var(log_var) if log_var is not None else None
        vec = self.target_stats.denormalize(out.pose.double().cpu().numpy())
        loc = out.locations.cpu().numpy() if getattr(out, "locations", None) is not None else None
        return vec, loc, sigma

    def reset(self) -> None:
        """Forget the streaming state (previous frame and current pose)."""
        self._prev: np.ndarray | None = None
        self._pose = np.eye(4)
        self._shape: tuple[int, ...] | None = None
        self._count = 0

    # -------------------------------------------------------------- public
    def predict(
        self,
        frames: Iterable[np.ndarray | str | os.PathLike[str]],
        batch_size: int = 8,
        progress: bool = False,
        total: int | None = None,
    ) -> Prediction:
        """Poses for a whole sequence of frames (paths or arrays); see :class:`Prediction`."""
        self.reset()
        vectors: list[np.ndarray] = []
        locations: list[np.ndarray] = []
        sigmas: list[np.ndarray] = []
        pending: list[np.ndarray] = []
        prev: np.ndarray | None = None
        n = 0
        bar = progress_bar(total=total, disable=not progress, unit="frame", desc="predict")
        with bar:
            for i, frame in enumerate(frames):
                cur = self._prepare(frame, i)
                n += 1
                if prev is not None:
                    pending.append(np.stack([prev, cur]))
                prev = cur
                if len(pending) == batch_size:
                    self._collect(self._run(pending), vectors, locations, sigmas)
                    pending = []
                bar.update(1)
            if pending:
                self._collect(self._run(pending), vectors, locations, sigmas)
        if n < 2:
            raise PredictError(f"need at least 2 frames to estimate motion, got {n}")
        rel = np.concatenate(vectors)
        poses = integrate(vector_to_pose(rel))
        locs = np.concatenate(locations) if locations else None
        sigma = np.concatenate(sigmas) if sigmas else None
        self.reset()
        return Prediction(poses, rel, locs, sigma)

    @staticmethod
    def _collect(out: tuple[np.ndarray, np.ndarray | None, np.ndarray | None], vectors: list[np.ndarray],
                 locations: list[np.ndarray], sigmas: list[np.ndarray]) -> None:
        vec, loc, sigma = out
        vectors.append(vec)
        if loc is not None:
            locations.append(loc)
        if sigma is not None:
            sigmas.append(sigma)

    def step(self, frame: np.ndarray | str | os.PathLike[str]) -> np.ndarray:
        """Feed one frame; return the current absolute pose ``[4, 4]`` (identity for the first)."""
        cur = self._prepare(frame, self._count)
        self._count += 1
        if self._prev is not None:
            vec, _, _ = self._run([np.stack([self._prev, cur])])
            self._pose = self._pose @ vector_to_pose(vec[0])
        self._prev = cur
        return self._pose.copy()


def iter_video(path: str | os.PathLike[str]) -> Iterator[np.ndarray]:
    """Frames of a video file as grayscale arrays (OpenCV)."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise PredictError(f"video {p} does not exist")
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise PredictError(f"cannot open video {p} (unsupported format or not a video)")
    try:
        first = True
        while True:
            ok, frame = cap.read()
            if not ok:
                if first:
                    raise PredictError(f"video {p} has no decodable frame")
                break
            first = False
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    finally:
        cap.release()


def video_frame_count(path: str | os.PathLike[str]) -> int | None:
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    cap.release()
    return n or None
