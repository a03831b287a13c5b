"""DeepVO (Wang et al., ICRA 2017): a FlowNetS-style encoder and two LSTM layers.

The full-image baseline that RAM-VO is compared with. The two frames of a pair
are stacked as channels (``[B, 2, H, W]``: grayscale frames t and t+1, here at
the config's height x width, 1200 x 360 for KITTI; the original used RGB at
1280 x 384) and go through the nine convolutions of FlowNetS' contracting part::

    name     kernel  stride  channels
    conv1    7x7     2       64
    conv2    5x5     2       128
    conv3    5x5     2       256
    conv3_1  3x3     1       256
    conv4    3x3     2       512
    conv4_1  3x3     1       512
    conv5    3x3     2       512
    conv5_1  3x3     1       512
    conv6    3x3     2       1024

each padded by ``kernel // 2`` and followed by LeakyReLU(0.1) (and batch norm
before it when ``batch_norm``). The conv6 map is flattened (1024 x 6 x 19 =
116,736 values at 1200 x 360, hence the very large first LSTM layer, as in the
original) and fed to a 2-layer LSTM of ``cfg.hidden`` units (1000 in DeepVO),
whose top state goes through a linear head to the 6-DoF relative pose
``(roll, pitch, yaw, x, y, z)``.

Pairs, not sequences: ramvo trains DeepVO on independent frame pairs exactly
like RAM-VO (same trainer, same targets, same batches), so in :meth:`DeepVO.forward`
the LSTM sees a sequence of length one per pair, from a zero state. It then
acts as a gated two-layer feed-forward network: the recurrent matrices
``weight_hh`` multiply a zero state and receive no gradient (they are still
counted, as in the original). The original DeepVO unrolls the LSTM over longer
clips; :meth:`DeepVO.forward_sequence` does that for a whole clip
``[B, N, H, W]``, carrying the state from pair to pair, and trains every weight.

ESP-VO's uncertainty (Wang et al., IJRR 2018) is available as an option: with
``uncertainty=True`` a second linear head predicts the log-variance of each pose
component and :func:`ramvo.train.losses.gaussian_nll` is the matching loss.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import NamedTuple

import torch
import torch.nn as nn

from ..configs import RamvoConfig
from ..errors import ModelError
from .base import RamvoOutput, VOModel

__all__ = [
    "ConvSpec",
    "ENCODER",
    "DeepVO",
    "encoder_shapes",
    "deepvo_param_count",
    "deepvo_macs",
]

LEAKY_SLOPE = 0.1
"""Negative slope of the LeakyReLU after every convolution (FlowNetS, DeepVO)."""
IN_CHANNELS = 2
"""Input channels: the two grayscale frames of a pair."""
POSE_DIM = 6
"""Outputs of the pose head: (roll, pitch, yaw, x, y, z)."""
_WIDE = 8
"""An LSTM input matrix wider than ``_WIDE`` times its height gets a Gaussian, not a QR, init."""


class ConvSpec(NamedTuple):
    """One convolution of the encoder (padding ``kernel // 2``)."""

    name: str
    kernel: int
    stride: int
    out_channels: int


ENCODER: tuple[ConvSpec, ...] = (
    ConvSpec("conv1", 7, 2, 64),
    ConvSpec("conv2", 5, 2, 128),
    ConvSpec("conv3", 5, 2, 256),
    ConvSpec("conv3_1", 3, 1, 256),
    ConvSpec("conv4", 3, 2, 512),
    ConvSpec("conv4_1", 3, 1, 512),
    ConvSpec("conv5", 3, 2, 512),
    ConvSpec("conv5_1", 3, 1, 512),
    ConvSpec("conv6", 3, 2, 1024),
)
"""The FlowNetS contracting part used by DeepVO, in order."""


def _conv_out(size: int, kernel: int, stride: int) -> int:
    pad = kernel // 2
    return (size + 2 * pad - kernel) // stride + 1


def encoder_shapes(height: int, width: int) -> list[tuple[int, int, int]]:
    """``(channels, height, width)`` after each convolution of :data:`ENCODER`.

    ``encoder_shapes(360, 1200)[-1] == (1024, 6, 19)``.
    """
    shapes = []
    h, w = height, width
    for spec in ENCODER:
        h, w = _conv_out(h, spec.kernel, spec.stride), _conv_out(w, spec.kernel, spec.stride)
        shapes.append((spec.out_channels, h, w))
    return shapes


def _feature_size(height: int, width: int) -> int:
    c, h, w = encoder_shapes(height, width)[-1]
    return c * h * w


def _lstm_params(input_size: int, hidden: int) -> int:
    """One ``nn.LSTM`` layer: two weight matrices and two bias vectors of 4 gates."""
    return 4 * hidden * (input_size + hidden) + 8 * hidden


def deepvo_param_count(cfg: RamvoConfig, batch_norm: bool = True,
                       uncertainty: bool = False) -> int:
    """Parameters of ``DeepVO(cfg, batch_norm, uncertainty)``, computed analytically.

    Convolutions (``k*k*c_in*c_out``, plus ``c_out`` biases without batch norm
    or ``2 c_out`` batch-norm scales and shifts with it), the two LSTM layers
    (``4H(I+H) + 8H`` each, PyTorch keeps two bias vectors) and the head(s)
    (``6H + 6`` each): 493,569,782 for ``hidden=1000`` at 1200 x 360, 467M of
    them in the first LSTM layer's input matrix.
    """
    total, c_in = 0, IN_CHANNELS
    for spec in ENCODER:
        total += spec.kernel * spec.kernel * c_in * spec.out_channels
        total += 2 * spec.out_channels if batch_norm else spec.out_channels
        c_in = spec.out_channels
    H = cfg.hidden
    total += _lstm_params(_feature_size(cfg.height, cfg.width), H) + _lstm_params(H, H)
    heads = 2 if uncertainty else 1
    return total + heads * (POSE_DIM * H + POSE_DIM)


def deepvo_macs(cfg: RamvoConfig, uncertainty: bool = False) -> int:
    """Multiply-accumulates of one forward of one pair (one LSTM step).

    Counted as in :mod:`ramvo.model.cost`: convolutions
    (``H_out W_out c_out k^2 c_in``), the LSTM layers' two matrix products
    (``4H(I+H)`` each) and the linear head(s) (``6H``); batch norm, activations
    and the LSTM's element-wise gate arithmetic are not counted.
    """
    total, c_in = 0, IN_CHANNELS
    for spec, (c, h, w) in zip(ENCODER, encoder_shapes(cfg.height, cfg.width)):
        total += h * w * c * spec.kernel * spec.kernel * c_in
        c_in = c
    H = cfg.hidden
    total += 4 * H * (_feature_size(cfg.height, cfg.width) + H) + 4 * H * (H + H)
    heads = 2 if uncertainty else 1
    return total + heads * POSE_DIM * H


def _conv_block(c_in: int, spec: ConvSpec, batch_norm: bool) -> nn.Sequential:
    conv = nn.Conv2d(c_in, spec.out_channels, spec.kernel, spec.stride, spec.kernel // 2,
                     bias=not batch_norm)
    layers: list[nn.Module] = [conv]
    if batch_norm:
        layers.append(nn.BatchNorm2d(spec.out_channels))
    layers.append(nn.LeakyReLU(LEAKY_SLOPE, inplace=True))
    return nn.Sequential(*layers)


class DeepVO(VOModel):
    """DeepVO built from a :class:`RamvoConfig` (``model="deepvo"``).

    Uses ``cfg.height``, ``cfg.width`` (input size), ``cfg.hidden`` (LSTM
    units, 1000 in the paper) and ``cfg.init``; the attention fields are
    ignored. Parts: ``encoder`` (the nine convolutions, each a block named
    after :data:`ENCODER`), ``lstm`` (``nn.LSTM``, 2 layers, batch first),
    ``head`` (``Linear(H, 6)``) and, with ``uncertainty``, ``log_var_head``.

    Args:
        cfg: the config.
        batch_norm: batch norm after each convolution (DeepVO started from
            pretrained FlowNet weights; ramvo trains from scratch, where batch
            norm makes the deep encoder trainable at lr 1e-4).
        uncertainty: add the ESP-VO log-variance head (see :meth:`forward_uncertain`).
    """

    def __init__(self, cfg: RamvoConfig, batch_norm: bool = True,
                 uncertainty: bool = False) -> None:
        super().__init__()
        if cfg.model != "deepvo":
            raise ModelError(f"DeepVO cannot build model {cfg.model!r}; "
                             "use a config with model=deepvo")
        c, h, w = encoder_shapes(cfg.height, cfg.width)[-1]
        self.cfg = cfg
        self.batch_norm = batch_norm
        self.uncertainty = uncertainty
        self.feature_size = c * h * w
        blocks, c_in = [], IN_CHANNELS
        for spec in ENCODER:
            blocks.append((spec.name, _conv_block(c_in, spec, batch_norm)))
            c_in = spec.out_channels
        self.encoder = nn.Sequential(OrderedDict(blocks))
        self.lstm = nn.LSTM(self.feature_size, cfg.hidden, num_layers=2, batch_first=True)
        self.head = nn.Linear(cfg.hidden, POSE_DIM)
        self.log_var_head = nn.Linear(cfg.hidden, POSE_DIM) if uncertainty else None
        self.uncertain = bool(uncertainty)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Initialise every weight.

        With ``cfg.init == "he"``: Kaiming-normal convolutions (for the
        LeakyReLU slope) with zero biases, and the heads at unit gain. Always:
        LSTM matrices orthogonal, except an input matrix more than 8 times
        wider than tall (the first layer's, 4H x 116,736 at full size), whose
        i.i.d. ``N(0, 1/in)`` rows are already nearly orthonormal and which
        would cost a QR of that size; biases zero but the forget gates' (1).
        The log-variance head starts at zero (unit variance).
        """
        if self.cfg.init == "he":
            for module in self.encoder.modules():
                if isinstance(module, nn.Conv2d):
                    nn.init.kaiming_normal_(module.weight, a=LEAKY_SLOPE,
                                            nonlinearity="leaky_relu")
                    if module.bias is not None:
                        nn.init.zeros_(module.bias)
            nn.init.kaiming_normal_(self.head.weight, nonlinearity="linear")
            nn.init.zeros_(self.head.bias)
        H = self.cfg.hidden
        for name, param in self.lstm.named_parameters():
            if name.startswith("weight"):
                rows, cols = param.shape
                if cols > _WIDE * rows:
                    nn.init.normal_(param, 0.0, cols ** -0.5)
                else:
                    nn.init.orthogonal_(param)
            else:
                nn.init.zeros_(param)
                if name.startswith("bias_ih"):
                    with torch.no_grad():
                        param[H:2 * H].fill_(1.0)  # gate order: input, forget, cell, output
        if self.log_var_head is not None:
            nn.init.zeros_(self.log_var_head.weight)
            nn.init.zeros_(self.log_var_head.bias)

    # ---- forward ------------------------------------------------------------
    def _check_frames(self, x: torch.Tensor, what: str, channels: str) -> None:
        H, W = self.cfg.height, self.cfg.width
        if x.dim() != 4 or tuple(x.shape[2:]) != (H, W) or (channels == "2" and x.shape[1] != 2):
            raise ModelError(f"DeepVO expects {what} [B, {channels}, {H}, {W}], got "
                             f"{list(x.shape)}; resize frames to the config's height x width")

    def encode(self, pair: torch.Tensor) -> torch.Tensor:
        """Flattened conv6 features: ``[B, 2, H, W] -> [B, 1024 * h6 * w6]``."""
        return self.encoder(pair).flatten(1)

    def _top_states(self, pair: torch.Tensor) -> torch.Tensor:
        """``[B, 2, H, W] -> [B, hidden]``: one LSTM step from a zero state."""
        if not torch.jit.is_tracing():
            self._check_frames(pair, "image pairs", "2")
        features = self.encode(pair).unsqueeze(1)  # [B, 1, F]
        out, _ = self.lstm(features)  # [B, 1, hidden]
        return out[:, 0]

    def _output(self, pose: torch.Tensor) -> RamvoOutput:
        """Wrap ``pose [B, 6]`` with the empty attention and RL fields."""
        B = pose.shape[0]
        empty = pose.new_zeros
        return RamvoOutput(
            pose=pose,
            locations=empty(B, 0, 2),
            actions=empty(B, 0, 2),
            log_probs=empty(B, 0),
            baselines=empty(B, 0),
            states=empty(B, 0, self.cfg.hidden),
            means=empty(B, 0, 2),
            stds=empty(B, 0, 2),
            step_poses=empty(B, 0, 6),
        )

    def forward(self, pair: torch.Tensor, deterministic: bool = False,
                generator: torch.Generator | None = None) -> RamvoOutput:
        """Relative pose of each pair ``[B, 2, H, W]`` -> :class:`RamvoOutput`.

        ``pose`` is ``[B, 6]``; there is no attention, so ``locations`` is
        ``[B, 0, 2]`` and the RL fields are empty (``[B, 0]``, ``[B, 0, k]``).
        ``deterministic`` and ``generator`` are accepted for the trainer's
        interface and change nothing (the model draws no random numbers).
        """
        return self._output(self.head(self._top_states(pair)))

    def infer(self, pair: torch.Tensor) -> RamvoOutput:
        """Prediction (the same as :meth:`forward`: DeepVO draws no random numbers)."""
        return self(pair)

    def forward_uncertain(self, pair: torch.Tensor) -> tuple[RamvoOutput, torch.Tensor]:
        """Like :meth:`forward`, plus the ESP-VO log-variance ``[B, 6]`` of each pose component."""
        if self.log_var_head is None:
            raise ModelError("this DeepVO has no uncertainty head; build it with uncertainty=True")
        h = self._top_states(pair)
        return self._output(self.head(h)), self.log_var_head(h)

    def forward_sequence(
        self,
        frames: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """DeepVO as published: one LSTM unrolled over a clip.

        ``frames [B, N, H, W]`` (N >= 2 consecutive frames) -> poses
        ``[B, N-1, 6]`` of the N-1 consecutive pairs, and the LSTM state
        ``(h, c)``, each ``[2, B, hidden]``, to continue with the next clip
        (``state=None`` starts from zeros). For N = 2 and no state this equals
        :meth:`forward`.
        """
        self._check_frames(frames, "clips", "N")
        B, N = frames.shape[:2]
        if N < 2:
            raise ModelError(f"forward_sequence needs at least 2 frames per clip, got {N}")
        pairs = torch.stack((frames[:, :-1], frames[:, 1:]), dim=2)  # [B, N-1, 2, H, W]
        features = self.encode(pairs.flatten(0, 1)).view(B, N - 1, -1)  # [B, N-1, F]
        out, state = self.lstm(features, state)  # [B, N-1, hidden]
        return self.head(out), state

    # ---- cost (see VOModel): analytic -------------------------------------
    @classmethod
    def param_counts(cls, cfg: RamvoConfig) -> dict[str, int]:
        n = deepvo_param_count(cfg, uncertainty=cfg.uncertainty)
        return {"params": n, "params_total": n}

    @classmethod
    def macs_per_pair(cls, cfg: RamvoConfig) -> int:
        return deepvo_macs(cfg, uncertainty=cfg.uncertainty)

    @classmethod
    def weight_bytes_per_pair(cls, cfg: RamvoConfig) -> int:
        """Each float32 weight read once per pair (one LSTM step)."""
        return 4 * deepvo_param_count(cfg, uncertainty=cfg.uncertainty)
