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

The model knows the camera and frame rate of its training data (stored in the
checkpoint; KITTI 00's camera at 10 Hz is assumed for a checkpoint that stores none).
Frames of another camera need its calibration: with ``camera=`` each frame is resampled
into the model's camera (:mod:`ramvo.data.camera`) before the preprocessing of training;
without it, frames of another size are only resized, and a warning says so.
``predict(frames, fps=...)`` keeps one frame in ``k`` of a stream whose rate is about ``k``
times the model's, and warns about a rate far from it otherwise.

N frames (N kept frames, with ``fps``) give N poses; the first is the identity. The
model predicts as it was trained (:meth:`ramvo.model.ramvo.RamVO.infer`): the poses of
``predict_rollouts`` sampled rollouts averaged, with draws fixed by ``predict_seed``, so
predictions are repeatable.
"""

from __future__ import annotations

import itertools
import logging
import os
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np
import torch

from .configs import RamvoConfig
from .data.camera import (
    KITTI_CAMERA,
    KITTI_RATE_HZ,
    Camera,
    Resampling,
    rate_step,
    same_size,
)
from .data.preprocess import (
    ImageStats,
    PreprocessSettings,
    normalize,
    preprocess,
    to_gray,
)
from .data.targets import TargetStats
from .device import resolve_device
from .errors import CalibrationError, CheckpointError, PredictError
from .geometry import integrate, vector_to_pose
from .loading import LoadedModel, load_model
from .model.inference import fused, has_uncertainty_head, infer_batch
from .prefetch import prefetch
from .prior import apply_prior, check_prior
from .progress import progress_bar
from .sources import iter_video, video_frame_count, video_rate  # noqa: F401 - re-exported (documented here)

log = logging.getLogger(__name__)

#: Checkpoints shipped inside the package (``ramvo/weights/NAME.pt``).
PRETRAINED = ("kitti-subset", "synth-gt-road", "synth-gt")
"""The bundled checkpoints: ``kitti-subset`` (fine-tuned on the shared KITTI subset),
``synth-gt-road`` (the synthetic pretraining it was fine-tuned from, no real image: for
``--init-from``, e.g. to rerun the bundled recipe) and ``synth-gt`` (the earlier pretraining
that the paper tables' ``pretrained`` recipe and earlier bundled weights fine-tuned)."""


def pair_batches(inputs: Iterable[np.ndarray], batch_size: int, count: list[int] | None = None,
                 on_frame: Callable[[int], object] | None = None) -> Iterator[list[np.ndarray]]:
    """The consecutive pairs ``[2, H, W]`` of the model inputs ``inputs``, ``batch_size`` at a
    time (the last batch shorter); ``count[0]`` counts the inputs and ``on_frame(1)`` is called
    for each (a progress bar's ``update``)."""
    pending: list[np.ndarray] = []
    prev: np.ndarray | None = None
    for cur in inputs:
        if count is not None:
            count[0] += 1
        if prev is not None:
            pending.append(np.stack([prev, cur]))
        prev = cur
        if len(pending) == batch_size:
            yield pending
            pending = []
        if on_frame is not None:
            on_frame(1)
    if pending:
        yield pending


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
    indices: ``[N]`` the input frame of each pose (``0, k, 2k...`` when ``fps`` kept one frame in ``k``).
    """

    poses: np.ndarray
    relative: np.ndarray
    locations: np.ndarray | None
    sigma: np.ndarray | None = None
    indices: np.ndarray | None = None


class Odometry:
    """A trained RAM-VO model ready to turn frames into poses.

    ``model_camera`` and ``model_fps``: the camera and frame rate of the training data (None:
    KITTI 00's camera at 10 Hz, assumed). ``camera``: the camera of the frames to predict
    (None: they are only resized); setting the attribute takes effect at the next
    :meth:`predict` or :meth:`reset`. ``prior``: the motion prior on every predicted pair,
    ``"none"`` or ``"planar"`` (roll and pitch set to zero: a camera on a car; :mod:`ramvo.prior`).
    """

    def __init__(
        self,
        model: torch.nn.Module,
        config: RamvoConfig,
        image_stats: ImageStats,
        target_stats: TargetStats,
        settings: PreprocessSettings | None = None,
        device: str | torch.device = "cpu",
        *,
        model_camera: Camera | None = None,
        model_fps: float | None = None,
        camera: Camera | None = None,
    ) -> None:
        device = resolve_device(device, PredictError)
        # an inference copy with the coarse glimpse encoders fused (same outputs, fewer calls)
        self.model = fused(model.to(device)).eval()
        self.config = config
        self.image_stats = image_stats
        self.target_stats = target_stats
        self.settings = settings or PreprocessSettings(width=config.width, height=config.height)
        self.device = torch.device(device)
        #: whether the checkpoint stored no camera or rate, so that KITTI 00's at 10 Hz are assumed
        self.camera_assumed = model_camera is None or model_fps is None
        self.model_camera = model_camera or KITTI_CAMERA
        self.model_fps = float(model_fps or KITTI_RATE_HZ)
        self.camera = camera
        self.prior = "none"
        #: frames decoded and preprocessed ahead of the model in a background thread (0: none)
        self.prefetch_depth = 16
        self.reset()

    @property
    def prior(self) -> str:
        """The motion prior applied to every predicted pair (:data:`ramvo.prior.PRIORS`)."""
        return self._prior

    @prior.setter
    def prior(self, value: str) -> None:
        self._prior = check_prior(value)

    # ------------------------------------------------------------------ load
    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], device: str = "cpu", rollouts: int | None = None,
                        seed: int | None = None, camera: Camera | None = None) -> "Odometry":
        """Load a checkpoint (a path or a bundled name); ``rollouts`` and ``seed`` replace its
        ``predict_rollouts`` and ``predict_seed`` (how :meth:`predict` samples the policy);
        ``camera``: the camera of the frames to predict (see :class:`Odometry`)."""
        resolve_device(device, PredictError)  # before the (slow) load
        loaded = load_model(resolve_checkpoint(path), {"predict_rollouts": rollouts, "predict_seed": seed},
                            error=PredictError)
        return cls.from_loaded(loaded, device, camera)

    @classmethod
    def from_loaded(cls, loaded: LoadedModel, device: str = "cpu", camera: Camera | None = None) -> "Odometry":
        """An :class:`Odometry` of a model :func:`ramvo.loading.load_model` read."""
        return cls(loaded.model, loaded.config, loaded.image_stats, loaded.target_stats, loaded.settings, device,
                   model_camera=loaded.camera, model_fps=loaded.fps, camera=camera)

    @classmethod
    def from_pretrained(cls, name: str = "kitti-subset", device: str = "cpu", rollouts: int | None = None,
                        seed: int | None = None, camera: Camera | None = None) -> "Odometry":
        return cls.from_checkpoint(pretrained_path(name), device, rollouts, seed, camera)

    # ------------------------------------------------------------- internals
    def _prepare(self, frame: np.ndarray | str | os.PathLike[str], index: int) -> np.ndarray:
        """The model's input ``[H, W]`` float32 of one frame (decoded, resampled, preprocessed)."""
        return self._prepare_gray(self._gray(frame, index), self._where(frame, index))

    @staticmethod
    def _where(frame: object, index: int) -> str:
        return str(frame) if isinstance(frame, (str, os.PathLike)) else f"#{index}"

    def _gray(self, frame: np.ndarray | str | os.PathLike[str], index: int) -> np.ndarray:
        """A frame decoded to ``uint8 [H, W]``; the first one fixes the sequence's size and its view."""
        where = self._where(frame, index)
        gray = to_gray(frame, where)
        if self._shape is None:
            self._shape = gray.shape
            self._mapping = self._view((gray.shape[1], gray.shape[0]), where)
        elif gray.shape != self._shape:
            raise PredictError(
                f"frame {where} is {gray.shape[1]}x{gray.shape[0]} but the first frame was "
                f"{self._shape[1]}x{self._shape[0]}; all frames of a sequence must have one size"
            )
        return gray

    def _prepare_gray(self, gray: np.ndarray, where: str = "") -> np.ndarray:
        """The model's input of a decoded frame (:meth:`_gray`): resampled into the model's
        camera when :attr:`camera` is set, preprocessed as in training, z-scored."""
        if self._mapping is not None:
            gray = self._mapping.apply(gray)
        return normalize(preprocess(gray, self.settings), self.image_stats)

    def model_camera_text(self) -> str:
        """``"the model's camera (fx 718.9, ... at 1241x376)"``, saying when it is assumed."""
        note = "; assumed, its checkpoint stores none" if self.camera_assumed else ""
        return f"the model's camera ({self.model_camera.describe()}{note})"

    def _view(self, size: tuple[int, int], where: str) -> Resampling | None:
        """How frames of ``size = (width, height)`` reach the model's camera: resampled with
        :attr:`camera`, or (None) only resized, with a warning when their size is not the model's."""
        if self.camera is None:
            if not same_size(size, self.model_camera):
                warnings.warn(
                    f"frames are {size[0]}x{size[1]} but {self.model_camera_text()} is not of that size: resizing "
                    "them changes the field of view, so rotations and scale come out wrong unless the lens "
                    "matches; give the frames' calibration (--calib FILE, or camera= in the library)",
                    stacklevel=4,
                )
            return None
        if self.camera.size != size:
            raise PredictError(
                f"frame {where} is {size[0]}x{size[1]} but the calibration is for {self.camera.width}x"
                f"{self.camera.height} frames; give the calibration of frames of this size"
            )
        mapping = Resampling(self.camera, self.model_camera)
        log.info("calibration %s: %s", self.camera.describe(), mapping.describe())
        return mapping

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
        if self.prior != "none":
            vec = apply_prior(vec, self.prior)
        loc = out.locations.cpu().numpy() if getattr(out, "locations", None) is not None else None
        return vec, loc, sigma

    def reset(self) -> None:
        """Forget the streaming state (previous frame and current pose)."""
        self._prev: np.ndarray | None = None
        self._pose = np.eye(4)
        self._shape: tuple[int, ...] | None = None
        self._mapping: Resampling | None = None
        self._count = 0

    def frame_step(self, fps: float | None) -> int:
        """Keep one frame in this many of a ``fps`` stream (1 for None); warns about a rate far from
        the model's (see :func:`ramvo.data.camera.rate_step`)."""
        if fps is None:
            return 1
        try:
            k, warning = rate_step(fps, self.model_fps)
        except CalibrationError as exc:
            raise PredictError(str(exc)) from None
        if warning is not None:
            warnings.warn(warning + (" (assumed: the checkpoint stores no rate)" if self.camera_assumed else ""),
                          stacklevel=3)
        if k > 1:
            log.info("frames at %g Hz, the model's rate is %g Hz: 1 frame in %d kept (%.3g Hz)",
                     fps, self.model_fps, k, fps / k)
        return k

    # -------------------------------------------------------------- public
    def predict(
        self,
        frames: Iterable[np.ndarray | str | os.PathLike[str]],
        batch_size: int = 8,
        progress: bool = False,
        total: int | None = None,
        fps: float | None = None,
    ) -> Prediction:
        """Poses for a whole sequence of frames (paths or arrays); see :class:`Prediction`.

        ``fps``: the frames' rate; one frame in :meth:`frame_step` is kept, and the poses are those
        of the kept frames (``Prediction.indices``).
        """
        k = self.frame_step(fps)
        frames = itertools.islice(frames, 0, None, k)
        total = None if total is None else -(-total // k)
        self.reset()
        vectors: list[np.ndarray] = []
        locations: list[np.ndarray] = []
        sigmas: list[np.ndarray] = []
        count = [0]
        bar = progress_bar(total=total, disable=not progress, unit="frame", desc="predict")
        with bar:
            for batch in pair_batches(self.prepared(frames), batch_size, count, bar.update):
                self._collect(self._run(batch), vectors, locations, sigmas)
        n = count[0]
        if n < 2:
            raise PredictError(f"need at least 2 frames to estimate motion, got {n}")
        rel = np.concatenate(vectors)
        poses = integrate(vector_to_pose(rel))
        locs = np.concatenate(locations) if locations else None
        sigma = np.concatenate(sigmas) if sigmas else None
        self.reset()
        return Prediction(poses, rel, locs, sigma, np.arange(n, dtype=np.int64) * k)

    def prepared(self, frames: Iterable[np.ndarray | str | os.PathLike[str]]) -> Iterable[np.ndarray]:
        """The model's inputs of ``frames``, decoded and preprocessed :attr:`prefetch_depth` frames
        ahead in a background thread (OpenCV releases the GIL), so that the forward pass of
        one batch overlaps the preparation of the next. The first frame is prepared here: it
        fixes the size and the resampling of the rest."""
        it = iter(enumerate(frames))
        first = next(it, None)
        if first is None:
            return
        yield self._prepare(first[1], first[0])
        yield from prefetch(it, lambda item: self._prepare(item[1], item[0]), self.prefetch_depth)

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
