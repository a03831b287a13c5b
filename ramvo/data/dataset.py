"""The training dataset: pairs of consecutive cached frames and their relative motion.

Item ``i`` of a :class:`PairDataset` is ``(pair, target)`` where ``pair`` is a
``float32 [2, H, W]`` tensor of frames ``t`` and ``t+1`` of one sequence,
z-scored with the training :class:`~ramvo.data.preprocess.ImageStats`, and
``target`` is the ``float32 [6]`` relative motion ``(roll, pitch, yaw, x, y,
z)`` of frame ``t+1`` in the camera frame of ``t``, normalised with the
training :class:`~ramvo.data.targets.TargetStats`. Pairs never straddle two
sequences. Frames are read from the memory-mapped caches two at a time.

Horizontal flip augmentation
----------------------------
With ``flip=True`` each item is mirrored with probability 1/2. Mirroring the
world through the camera's ``y-z`` plane (``x -> -x``) maps a pose ``T`` to
``M T M`` with ``M = diag(-1, 1, 1, 1)``, which negates roll, yaw and ``x`` of
the relative motion and keeps pitch, ``y`` and ``z``. The image such a
mirrored scene gives in the *same* camera is ``I'(u, v) = I(2 cx - u, v)``.
A plain ``fliplr`` gives ``I(W - 1 - u, v)`` instead, which equals the
mirrored-camera image only if the principal point is at the image centre. It
is not in KITTI (``cx = 607.19`` of 1241 pixels), so the flip here also shifts
the image horizontally by ``2 cx - (W - 1)`` pixels: about -24.8 pixels at
1200x360 for the 1241-pixel sequences, -20.8 for the 1226-pixel ones (pixel
centres at integers, ``cx`` scaled to the cached resolution), with linear
interpolation for the fractional part. Columns that come from outside the
source image are 0 after z-scoring (the mean intensity).

Time reversal and photometric augmentation
------------------------------------------
With ``reverse=True`` each item is played backwards with probability 1/2: the
frames swap and the target becomes the inverse motion ``T^-1`` (exact; with a
flip too, the mirrored inverse, since ``M T^-1 M = (M T M)^-1``). With
``photometric=s > 0`` each frame of an item gets its own gain and offset in
z-scored units, ``x' = (1 + a) x + b`` with ``a, b`` uniform in ``[-s, s]``
(an exposure change between the frames, as in KITTI); the label is unchanged.

Frame skipping
--------------
With ``skip=p > 0`` an item is, with probability ``p``, frames ``t`` and ``t+2``
instead of ``t`` and ``t+1``, with the exact composed motion ``T_t^-1 T_{t+2}``
as its target: the same street driven twice as fast (or filmed at half the
frame rate). It widens the range of speeds the model sees beyond those of the
training drives; the last pair of a sequence never skips. Flips and reversal
apply to the skipped pair as to any other. The target statistics are then those
of the mixture of one- and two-frame motions (:func:`stats_from_sequences`).

Static pairs
------------
With ``static=q > 0`` an item is, with probability ``q``, frame ``t`` shown twice with
the identity as its target: what a camera that does not move sees. A model that
recognises places instead of comparing its two frames predicts the drive's usual step
for it; this pair asks it to look at the second frame.

The draws of an item come in a fixed order (flip, reversal, photometric, skip, static),
each only when its augmentation is on.
"""

from __future__ import annotations

import logging
from typing import Sequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ..errors import DataError
from .cache import CachedSequence
from .preprocess import ImageStats, normalize
from .targets import TargetStats, inverse_targets, relative_targets, skip_targets

logger = logging.getLogger(__name__)

__all__ = ["FLIP_SIGNS", "PairDataset", "mirror_frames", "stats_from_sequences"]

#: Sign change of ``(roll, pitch, yaw, x, y, z)`` under a horizontal mirror.
FLIP_SIGNS = np.array([-1.0, 1.0, -1.0, -1.0, 1.0, 1.0])


def mirror_frames(frames: np.ndarray, cx: float, out: np.ndarray | None = None) -> np.ndarray:
    """Mirror images about the column ``cx``: ``float32 [..., H, W]`` -> same shape.

    ``out[..., v, u] = frames[..., v, 2 cx - u]`` (linear interpolation,
    0 outside the image): the image a camera with the same intrinsics sees of
    the world mirrored through its ``y-z`` plane. ``out``: a C-contiguous
    float32 array of the same shape to write into (not ``frames`` itself).
    """
    h, w = frames.shape[-2:]
    src = np.ascontiguousarray(frames, dtype=np.float32).reshape(-1, h, w)
    inverse_map = np.array([[-1.0, 0.0, 2.0 * cx], [0.0, 1.0, 0.0]])
    dst = np.empty_like(src) if out is None else out.reshape(-1, h, w)
    for k in range(src.shape[0]):
        cv2.warpAffine(
            src[k], inverse_map, (w, h), dst=dst[k], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT, borderValue=0.0,
        )
    return dst.reshape(frames.shape)


class PairDataset(Dataset):
    """Consecutive frame pairs of cached sequences (see the module docstring).

    Args:
        sequences: cached sequences; each gives ``len(seq) - 1`` pairs.
        image_stats: training image statistics for the z-score.
        target_stats: training target statistics; None for prediction, in
            which case sequences may lack poses and targets are zeros
            (``has_targets`` is False).
        flip: mirror each item with probability 1/2 (training augmentation).
        reverse: play each item backwards with probability 1/2 (training augmentation).
        photometric: strength of the per-frame gain and offset (0 = off).
        skip: probability that an item skips a frame (frames ``t``, ``t+2``; 0 = off).
        static: probability that an item is frame ``t`` twice, target the identity (0 = off).
        skipping: one flag per sequence, whether its pairs may skip (None: all); a pair of a
            sequence that may not still draws its skip (the draws stay those of every item) and
            keeps frames ``t``, ``t+1``.
    """

    def __init__(
        self,
        sequences: Sequence[CachedSequence],
        image_stats: ImageStats,
        target_stats: TargetStats | None,
        flip: bool = False,
        reverse: bool = False,
        photometric: float = 0.0,
        skip: float = 0.0,
        static: float = 0.0,
        skipping: Sequence[bool] | None = None,
    ) -> None:
        if not sequences:
            raise DataError("a pair dataset needs at least one sequence")
        self.sequences = list(sequences)
        self.image_stats = image_stats
        self.target_stats = target_stats
        self.flip = flip
        self.reverse = reverse
        self.photometric = float(photometric)
        self.skip = float(skip)
        if not 0.0 <= self.skip <= 1.0:
            raise DataError(f"skip is a probability in [0, 1], got {skip}")
        self.static = float(static)
        if not 0.0 <= self.static <= 1.0:
            raise DataError(f"static is a probability in [0, 1], got {static}")
        self.skipping = [True] * len(self.sequences) if skipping is None else [bool(x) for x in skipping]
        if len(self.skipping) != len(self.sequences):
            raise DataError(f"skipping needs one flag per sequence, got {len(self.skipping)} for {len(self.sequences)}")
        self.has_targets = target_stats is not None
        for seq in self.sequences:
            if len(seq) < 2:
                raise DataError(f"sequence {seq.name} has {len(seq)} frame(s); a pair needs at least 2")
            if self.has_targets and seq.poses is None:
                raise DataError(
                    f"sequence {seq.name} has no ground-truth poses ({seq.source}); "
                    "training and validation need poses/XX.txt"
                )
        counts = np.array([len(s) - 1 for s in self.sequences])
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        # Unnormalised targets [len(seq) - 1, 6] per sequence (small: 6 numbers a pair).
        self._raw_targets = [
            relative_targets(s.poses) if self.has_targets and s.poses is not None else None
            for s in self.sequences
        ]
        # the motion from frame t to t+2 [len(seq) - 2, 6], for frame skipping
        self._skip_targets = [
            skip_targets(s.poses)
            if self.has_targets and s.poses is not None and len(s) > 2 else None
            for s in self.sequences
        ]
        self._reversed_targets = [
            inverse_targets(raw) if raw is not None and reverse else None
            for raw in self._raw_targets
        ]

    def __len__(self) -> int:
        return int(self._starts[-1])

    def locate(self, index: int) -> tuple[int, int]:
        """``(sequence index, t)`` of pair ``index`` (frames ``t`` and ``t+1``)."""
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"pair index {index} out of range for {n} pairs")
        k = int(np.searchsorted(self._starts, index, side="right")) - 1
        return k, int(index - self._starts[k])

    def can_skip(self, index: int) -> bool:
        """Whether pair ``index`` has a frame ``t+2`` to skip to."""
        k, t = self.locate(index)
        return t + 2 < len(self.sequences[k])

    def raw_target(self, index: int, flipped: bool = False, reversed: bool = False,
                   skipped: bool = False, static: bool = False) -> np.ndarray:
        """Unnormalised target ``[6]`` float64 of pair ``index`` (zeros without targets); with
        ``skipped`` the motion from frame ``t`` to ``t+2``, with ``static`` none (zeros)."""
        k, t = self.locate(index)
        raw = self._raw_targets[k]
        if raw is None or static:
            return np.zeros(6)
        if skipped:
            if not self.can_skip(index):
                raise IndexError(f"pair {index} is the last of sequence {self.sequences[k].name}: no frame to skip to")
            v = self._skip_targets[k][t]
            if reversed:
                v = inverse_targets(v)
        elif reversed:
            inverse = self._reversed_targets[k]
            v = inverse[t] if inverse is not None else inverse_targets(raw[t])
        else:
            v = raw[t]
        return v * FLIP_SIGNS if flipped else v.copy()

    def item(self, index: int, flipped: bool = False, reversed: bool = False,
             photometric: np.ndarray | None = None, skipped: bool = False,
             static: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Pair ``index``, mirrored if ``flipped``, backwards if ``reversed``, with per-frame
        ``photometric [2, 2]`` (gain - 1, offset) rows, frames ``t`` and ``t+2`` if ``skipped``
        (and the pair is not its sequence's last), frame ``t`` twice if ``static``:
        ``(float32 [2, H, W], float32 [6])``."""
        k, t = self.locate(index)
        h, w = self.sequences[k].frames.shape[1:3]
        pair = np.empty((2, h, w), dtype=np.float32)
        target = self._fill(index, flipped, reversed, photometric, pair, skipped=skipped, static=static)
        return torch.from_numpy(pair), torch.from_numpy(target.astype(np.float32))

    def _fill(self, index: int, flipped: bool, reversed: bool, photometric: np.ndarray | None,
              out: np.ndarray, scratch: np.ndarray | None = None, skipped: bool = False,
              static: bool = False) -> np.ndarray:
        """Write pair ``index`` (augmented) into ``out [2, H, W]``; return its (normalised) target."""
        k, t = self.locate(index)
        seq = self.sequences[k]
        skipped = skipped and self.can_skip(index) and self.skipping[k] and not static
        if static:
            frames = seq.frames[[t, t]]
        else:
            frames = seq.frames[t : t + 3 : 2] if skipped else seq.frames[t : t + 2]
        if reversed:
            frames = frames[::-1]
        if flipped:
            scratch = np.empty_like(out) if scratch is None else scratch
            normalize(frames, self.image_stats, out=scratch)
            mirror_frames(scratch, seq.principal_point_x(), out=out)
        else:
            normalize(frames, self.image_stats, out=out)
        if photometric is not None:
            for f in range(2):
                out[f] *= np.float32(1.0 + photometric[f, 0])
                out[f] += np.float32(photometric[f, 1])
        target = self.raw_target(index, flipped, reversed, skipped, static)
        return self.target_stats.normalize(target) if self.target_stats is not None else target

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.item(index, *self._draw())

    def _draw(self) -> tuple[bool, bool, np.ndarray | None, bool, bool]:
        """This item's augmentation: (flip, reverse, photometric ``[2, 2]`` or None, skip, static)."""
        flipped = self.flip and bool(torch.rand(()) < 0.5)
        reversed = self.reverse and bool(torch.rand(()) < 0.5)
        photometric = None
        if self.photometric > 0:
            photometric = ((torch.rand(2, 2, dtype=torch.float64) * 2 - 1) * self.photometric).numpy()
        skipped = self.skip > 0 and bool(torch.rand(()) < self.skip)
        static = self.static > 0 and bool(torch.rand(()) < self.static)
        return flipped, reversed, photometric, skipped, static

    def batch(self, indices: Sequence[int], out: torch.Tensor | None = None,
              window: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        """Items ``indices`` stacked: ``(float32 [B, 2, H, W], float32 [B, 6])``.

        Equal to collating ``[self[i] for i in indices]`` (the same flips are
        drawn in the same order) but written straight into one batch array:
        no per-item arrays and no collate copy. ``out``: a float32 CPU tensor of
        at least ``B`` pairs to reuse (a fresh 100 MB array costs more in page
        faults than filling it); the images returned are a view of it.
        ``window``: the items come in windows of this many (``B`` a multiple of it)
        whose items take the flip and reversal of the window's first item (every
        item still draws all of its augmentation, so the random stream is the same);
        photometric jitter, skips and static pairs stay per item.
        """
        if window < 1 or len(indices) % window:
            raise ValueError(f"a batch of {len(indices)} items does not hold whole windows of {window}")
        first = self.sequences[self.locate(indices[0])[0]].frames
        h, w = first.shape[1:3]
        shape = (len(indices), 2, h, w)
        if out is not None and (out.dtype != torch.float32 or out.dim() != 4 or tuple(out.shape[1:]) != shape[1:]
                                or out.shape[0] < shape[0] or not out.is_contiguous()):
            raise ValueError(f"batch buffer of shape {tuple(out.shape)} cannot hold {shape}")
        pairs = np.empty(shape, dtype=np.float32) if out is None else out[: shape[0]].numpy()
        scratch = np.empty((2, h, w), dtype=np.float32) if self.flip else None
        targets = np.empty((len(indices), 6), dtype=np.float32)
        shared = (False, False)
        for b, index in enumerate(indices):
            aug = self._draw()
            if b % window == 0:
                shared = aug[:2]
            else:
                aug = (*shared, *aug[2:])
            seq = self.sequences[self.locate(index)[0]]
            if seq.frames.shape[1:3] != (h, w):
                raise DataError(f"sequence {seq.name} is cached at {seq.frames.shape[2]}x{seq.frames.shape[1]}, "
                                f"not {w}x{h} like the rest of the batch; rebuild its cache")
            flipped, reversed, photometric, skipped, static = aug
            targets[b] = self._fill(index, flipped, reversed, photometric, pairs[b], scratch, skipped, static)
        return torch.from_numpy(pairs), torch.from_numpy(targets)


def stats_from_sequences(
    sequences: Sequence[CachedSequence], stride: int = 10, skip: float | Sequence[float] = 0.0, reverse: bool = False,
    static: float = 0.0, weights: Sequence[float] | None = None,
) -> tuple[ImageStats, TargetStats]:
    """Training statistics: image mean/std of every ``stride``-th cached frame, target mean/std of all pairs.

    With frame skipping (``skip=p > 0``) or time reversal (``reverse``), as in
    :class:`PairDataset`, the target statistics are those of the mixture that training
    draws: each pair's one-frame motion weighted ``1 - p`` and its two-frame motion ``p``
    (the last pair of a sequence, which never skips, weighs 1), and with ``reverse`` each
    of them and its inverse weighted 1/2 (a reversed pair's forward step is about the
    negated one: its mean is about 0), and with ``static=q`` all of them weighted ``1 - q``
    beside the identity's zeros weighted ``q``. Flips are left out: they only change the signs of
    the small lateral components, so the statistics hardly move. Frames are read one at a
    time (a 256-bin histogram is accumulated), so the caches are never loaded whole.
    ``weights``: one per sequence, the weight of each of its pairs and frames (the share of an
    epoch a rehearsal drive is drawn with, :class:`~ramvo.train.trainer.Trainer`); None weighs
    every pair alike. ``skip``: one probability for all, or one per sequence. Every sequence needs poses.
    """
    if not sequences:
        raise DataError("statistics need at least one training sequence")
    if stride < 1:
        raise DataError(f"stride must be at least 1, got {stride}")
    skips = [float(skip)] * len(sequences) if np.isscalar(skip) else [float(p) for p in skip]
    if len(skips) != len(sequences):
        raise DataError(f"skip needs one probability per sequence, got {len(skips)} for {len(sequences)}")
    for name, value in [*(("skip", p) for p in skips), ("static", static)]:
        if not 0.0 <= value <= 1.0:
            raise DataError(f"{name} is a probability in [0, 1], got {value}")
    scale = [1.0] * len(sequences) if weights is None else [float(x) for x in weights]
    if len(scale) != len(sequences) or any(not (x >= 0) for x in scale) or not any(x > 0 for x in scale):
        raise DataError(f"statistics need one weight >= 0 per sequence, not all 0 (got {list(scale)} "
                        f"for {len(sequences)} sequences)")
    hist = np.zeros(256, dtype=np.float64)
    targets, pair_weights = [], []
    for seq, k, skip in zip(sequences, scale, skips):
        if seq.poses is None:
            raise DataError(f"sequence {seq.name} has no ground-truth poses ({seq.source}); it cannot be a training sequence")
        for t in range(0, len(seq), stride):
            hist += k * np.bincount(np.asarray(seq.frames[t]).ravel(), minlength=256)
        one = relative_targets(seq.poses)
        w = np.full(len(one), 1.0 - skip)
        w[-1:] = 1.0  # the last pair never skips (a one-frame sequence has none; PairDataset refuses it)
        targets.append(one)
        pair_weights.append(k * w)
        if skip > 0 and len(seq) > 2:
            targets.append(skip_targets(seq.poses))
            pair_weights.append(np.full(len(seq) - 2, k * skip))
    values = np.arange(256, dtype=np.float64)
    count = hist.sum()
    mean = float((hist * values).sum() / count)
    var = float((hist * (values - mean) ** 2).sum() / count)
    if var <= 0:
        raise DataError("the training frames are all one intensity; image statistics are undefined")
    vectors, w = np.concatenate(targets), np.concatenate(pair_weights)
    if reverse and len(vectors):  # each motion and its inverse, half the weight each
        vectors, w = np.concatenate([vectors, inverse_targets(vectors)]), np.concatenate([w, w]) / 2
    if static > 0:  # the identity's zeros, with its share of the total weight
        vectors = np.concatenate([vectors, np.zeros((1, 6))])
        w = np.concatenate([w * (1.0 - static), [static * w.sum()]])
    return ImageStats(mean=mean, std=var ** 0.5), TargetStats.from_vectors(vectors, w)
