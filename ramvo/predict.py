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
from typing import Any, Iterable, Iterator

import numpy as np
import torch

from .configs import RamvoConfig
from .data.preprocess import ImageStats, PreprocessSettings, normalize, preprocess, to_gray
from .data.targets import TargetStats
from .device import resolve_device
from .errors import CheckpointError, PredictError
from .geometry import vector_to_pose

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


def has_uncertainty_head(model: torch.nn.Module) -> bool:
    """Whether ``model`` predicts the variance of its poses (ESP-VO's head, ``uncertainty=true``)."""
    return getattr(model, "log_var_head", None) is not None


def _infer(model: torch.nn.Module, batch: torch.Tensor) -> tuple[Any, torch.Tensor | None]:
    """The prediction of a batch (the model's ``infer``), and the predicted log-variance of
    the normalised pose ``[B, 6]`` when the model has an uncertainty head (else None)."""
    if has_uncertainty_head(model):
        return model.forward_uncertain(batch)
    return model.infer(batch), None


def _sigma(log_var: torch.Tensor, target_stats: TargetStats) -> np.ndarray:
    """Predicted standard deviations in the targets' units from the normalised log-variance."""
    return np.exp(0.5 * log_var.double().cpu().numpy()) * target_stats.std


@torch.no_grad()
def _predict_normalised(
    model: torch.nn.Module, dataset: Any, device: torch.device | str, batch_size: int
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None, float | None]:
    """Normalised poses ``[M, 6]``, log-variances (or None), targets (or None) and the mean
    normalised supervised loss (or None) of a :class:`PairDataset`, in order."""
    from torch.utils.data import DataLoader

    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=0)
    has_targets = getattr(dataset, "has_targets", True)
    poses, log_vars, targets, losses = [], [], [], []
    for pair, target in loader:
        out, log_var = _infer(model, pair.to(device))
        poses.append(out.pose.cpu())
        if log_var is not None:
            log_vars.append(log_var.cpu())
        if has_targets:
            targets.append(target)
            losses.append(float(((out.pose.cpu() - target) ** 2).mean()) * len(pair))
    loss = sum(losses) / len(dataset) if losses else None
    return (torch.cat(poses), torch.cat(log_vars) if log_vars else None,
            torch.cat(targets) if targets else None, loss)


def predict_dataset(
    model: torch.nn.Module,
    dataset: Any,
    target_stats: TargetStats,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
) -> tuple[np.ndarray, float | None]:
    """Run ``model`` over a :class:`PairDataset` as it predicts (its ``infer``).

    Returns the denormalised relative vectors ``[M, 6]`` (float64) and the mean
    normalised supervised loss (None if the dataset has no targets).
    """
    pose, _, _, loss = _predict_normalised(model, dataset, device, batch_size)
    return target_stats.denormalize(pose.double().numpy()), loss


def predict_dataset_sigma(
    model: torch.nn.Module,
    dataset: Any,
    target_stats: TargetStats,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Like :func:`predict_dataset` for a model with an uncertainty head (ESP-VO's ``forward_uncertain``).

    Returns the denormalised relative vectors ``[M, 6]``, their predicted
    standard deviations ``[M, 6]`` in the same units (the head predicts the
    log-variance of the normalised targets), and the denormalised targets
    ``[M, 6]`` (None if the dataset has none), all float64.
    """
    if not has_uncertainty_head(model):
        raise ValueError(f"{type(model).__name__} has no uncertainty head")
    pose, log_var, target, _ = _predict_normalised(model, dataset, device, batch_size)
    assert log_var is not None
    truth = target_stats.denormalize(target.double().numpy()) if target is not None else None
    return target_stats.denormalize(pose.double().numpy()), _sigma(log_var, target_stats), truth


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
        from .export import fused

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
        from .model.factory import build_model
        from .train.checkpoint import load_checkpoint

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
        out, log_var = _infer(self.model, torch.from_numpy(np.stack(pairs)).to(self.device))
        sigma = _sigma(log_var, self.target_stats) if log_var is not None else None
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
        from .geometry import integrate
        from .progress import progress_bar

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
