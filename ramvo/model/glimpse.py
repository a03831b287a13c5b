"""The glimpse sensor and the glimpse network (paper, section III-A).

Locations are in normalised image coordinates ``l = (x, y)`` in ``[-1, 1]^2``:
x = -1 is the left-most pixel column and x = +1 the right-most one, y = -1 the
top row and y = +1 the bottom row. The pixel centre of a glimpse is

    col = round((x + 1) / 2 * (W - 1)),    row = round((y + 1) / 2 * (H - 1))

(:func:`location_to_pixels`; ``round`` is half-to-even, as ``torch.round``).
A patch of even side s centred there covers rows ``row - s/2 .. row + s/2 - 1``
and the same for columns; pixels outside the image read as zero.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F


def location_to_pixels(l: Any, height: int, width: int, round: bool = False) -> Any:
    """Map locations ``[..., 2]`` (x, y in [-1, 1]) to pixel centres ``[..., 2]`` (col, row).

    Works on torch tensors and numpy arrays. With ``round=True`` the result is
    the integer pixel the glimpse sensor centres its patches on.
    """
    if isinstance(l, torch.Tensor):
        col = (l[..., 0] + 1) / 2 * (width - 1)
        row = (l[..., 1] + 1) / 2 * (height - 1)
        px = torch.stack([col, row], dim=-1)
        return torch.round(px).long() if round else px
    import numpy as np

    px = (np.asarray(l, dtype=np.float64) + 1) / 2 * np.array([width - 1, height - 1])
    return np.round(px).astype(np.int64) if round else px


def pixels_to_location(px: Any, height: int, width: int) -> Any:
    """Inverse of :func:`location_to_pixels`: pixel centres (col, row) -> locations (x, y)."""
    if isinstance(px, torch.Tensor):
        px = px.float()
        return torch.stack([px[..., 0] / (width - 1), px[..., 1] / (height - 1)], dim=-1) * 2 - 1
    import numpy as np

    return np.asarray(px, dtype=np.float64) / np.array([width - 1, height - 1]) * 2 - 1


class GlimpseSensor(nn.Module):
    """Cut ``scales`` square patches of side patch * 2**k around a location, pool all to ``patch``.

    Every glimpse reads the largest patch straight from the image
    (:meth:`window`: the part inside the image, zeros outside), and the
    smaller patches are its central crops
    (:meth:`pyramid`). Nothing pads the pair: a zero-padded copy would write
    the whole pair again (5 MB at 1200 x 360) for every pair.
    """

    def __init__(self, patch: int = 32, scales: int = 3) -> None:
        super().__init__()
        self.patch = patch
        self.scales = scales
        self.sizes = [patch * 2**k for k in range(scales)]  # [32, 64, 128]
        self.margin = self.sizes[-1] // 2  # from the centre to the largest patch's edge: 64
        # offsets of the largest patch's rows/cols from its centre: [-64 .. 63]
        offsets = torch.arange(self.sizes[-1]) - self.margin
        self.register_buffer("offsets", offsets, persistent=False)

    def window(self, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        """The largest patch ``[N, C, S, S]`` centred at ``l [N, 2]``, zero outside the image.

        ``N`` is a multiple ``K B`` of the pairs ``[B, C, H, W]``: rows
        ``b K .. b K + K - 1`` of ``l`` look at pair ``b`` (K rollouts of each pair, the
        pair itself never copied). Reads the unpadded pair: the patch's rows and columns
        are clamped into the image for one gather over the whole batch, and the
        pixels whose row or column falls outside are then set to zero.
        """
        B, C, height, width = pair.shape
        S = self.sizes[-1]
        l = l.detach().clamp(-1.0, 1.0)  # a centre outside the image is moved onto its edge
        centre = location_to_pixels(l, height, width, round=True)  # [N, 2] (col, row)
        rows = centre[:, 1:2] + self.offsets  # [N, S] rows of the image, may fall outside it
        cols = centre[:, 0:1] + self.offsets  # [N, S]
        inside = (((rows >= 0) & (rows < height))[:, :, None]
                  & ((cols >= 0) & (cols < width))[:, None, :])  # [N, S, S]
        flat = (rows.clamp(0, height - 1)[:, :, None] * width
                + cols.clamp(0, width - 1)[:, None, :]).reshape(B, 1, -1)  # [B, 1, K*S*S]
        big = torch.gather(pair.flatten(2), 2, flat.expand(-1, C, -1))  # [B, C, K*S*S]
        big = big.reshape(B, C, -1, S, S).transpose(1, 2).reshape(-1, C, S, S)  # [N, C, S, S]
        return torch.where(inside[:, None], big, torch.zeros((), dtype=big.dtype))

    def pyramid(self, big: torch.Tensor) -> torch.Tensor:
        """Largest patches ``[B, C, S, S]`` -> ``[B, scales, C, patch, patch]``.

        Scale 0 is the central ``patch`` x ``patch`` crop at full resolution,
        scale k the central 2**k larger crop average-pooled by 2**k.
        """
        S = self.sizes[-1]
        patches = []
        for size in self.sizes:
            start = (S - size) // 2
            crop = big[:, :, start:start + size, start:start + size]
            if size != self.patch:
                crop = F.avg_pool2d(crop, size // self.patch)
            patches.append(crop)
        return torch.stack(patches, dim=1)

    def forward(self, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        """``pair [B, C, H, W]``, ``l [B, 2]`` -> patches ``[B, scales, C, patch, patch]``."""
        return self.pyramid(self.window(pair, l))


def _conv_stack(channels: list[int], strides: list[int], kernel: int) -> nn.Sequential:
    """Conv(kernel, 'same' padding) + ReLU for each consecutive channel pair; no pooling."""
    layers: list[nn.Module] = []
    for c_in, c_out, stride in zip(channels[:-1], channels[1:], strides):
        layers += [nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2), nn.ReLU()]
    return nn.Sequential(*layers)


class PatchEncoder(nn.Module):
    """One CNN pipeline: a ``[B, 2, p, p]`` patch -> a ``[B, out]`` feature vector.

    P1 (fine scale): six 3x3 convs 2-32-32-64-64-128-128, strides 1,1,2,1,2,2,
    so 32x32 -> 128x4x4 = 2048 features -> FC 256. P2, P3 (coarse scales): four
    5x5 convs 2-32-32-64-64, strides 1,2,2,2, so 32x32 -> 64x4x4 = 1024 -> FC 128.
    """

    def __init__(self, channels: list[int], strides: list[int], kernel: int, patch: int,
                 out: int) -> None:
        super().__init__()
        self.convs = _conv_stack(channels, strides, kernel)
        side = patch
        for s in strides:
            side = (side - 1) // s + 1
        self.fc = nn.Linear(channels[-1] * side * side, out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, 2, p, p]`` -> ``[B, out]`` (ReLU)."""
        # channels-last is oneDNN's native layout: no reorder around each convolution
        # (about 20 % faster at batch 32-64, forward and backward); the values are unchanged
        x = x.contiguous(memory_format=torch.channels_last)
        return F.relu(self.fc(self.convs(x).flatten(1)))


class GroupedEncoders(nn.Module):
    """Several :class:`PatchEncoder` of one architecture run as one grouped-convolution stack.

    Built from trained encoders for inference: each convolution of the stack
    has ``groups = len(encoders)`` and holds the encoders' kernels side by
    side, so ``n`` pipelines cost one convolution call per layer instead of
    ``n``. The outputs equal the separate encoders' up to float rounding. The
    weights are detached copies kept as non-persistent buffers: not trained,
    not in the state dict (the training layout and checkpoints are unchanged).
    """

    def __init__(self, encoders: list[PatchEncoder]) -> None:
        super().__init__()
        n = len(encoders)
        convs = [[m for m in e.convs if isinstance(m, nn.Conv2d)] for e in encoders]
        if len({len(c) for c in convs}) != 1:
            raise ValueError("grouped encoders need the same architecture")
        self.groups = n
        self.layers: list[tuple[int, int]] = []  # (stride, padding) per convolution
        for k, first in enumerate(convs[0]):
            if any((c[k].in_channels, c[k].out_channels, c[k].kernel_size, c[k].stride, c[k].padding)
                   != (first.in_channels, first.out_channels, first.kernel_size, first.stride, first.padding)
                   for c in convs):
                raise ValueError("grouped encoders need the same architecture")
            self.register_buffer(f"w{k}", torch.cat([c[k].weight.detach() for c in convs]).clone(),
                                 persistent=False)
            self.register_buffer(f"b{k}", torch.cat([c[k].bias.detach() for c in convs]).clone(),
                                 persistent=False)
            self.layers.append((first.stride[0], first.padding[0]))
        for k, e in enumerate(encoders):
            self.register_buffer(f"fc_w{k}", e.fc.weight.detach().clone(), persistent=False)
            self.register_buffer(f"fc_b{k}", e.fc.bias.detach().clone(), persistent=False)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        """``[B, n, 2, p, p]`` (one patch per encoder) -> ``[B, n * out]`` (the encoders' outputs, concatenated)."""
        x = patches.flatten(1, 2).contiguous(memory_format=torch.channels_last)
        for k, (stride, padding) in enumerate(self.layers):
            x = F.relu(F.conv2d(x, getattr(self, f"w{k}"), getattr(self, f"b{k}"), stride=stride,
                                padding=padding, groups=self.groups))
        parts = x.chunk(self.groups, dim=1)  # encoder k in channels k*C .. (k+1)*C - 1
        return torch.cat([F.relu(F.linear(part.flatten(1), getattr(self, f"fc_w{k}"), getattr(self, f"fc_b{k}")))
                          for k, part in enumerate(parts)], dim=1)


class GlimpseNetwork(nn.Module):
    """Sensor + encoders: (pair, l) -> glimpse vector g = what * where, ``[B, 512]``.

    "what" concatenates the P1 (256), P2 (128) and P3 (128) features, optionally
    layer-normalised (no affine parameters, so the parameter count is the
    paper's) to keep the LSTM inputs O(1). "where" encodes l with
    FC 2->256, ReLU, FC 256->512. The product is left linear (no ReLU): the
    signs carry the location modulation into the core.
    """

    def __init__(self, patch: int = 32, scales: int = 3, norm: bool = True) -> None:
        super().__init__()
        self.sensor = GlimpseSensor(patch, scales)
        fine = PatchEncoder([2, 32, 32, 64, 64, 128, 128], [1, 1, 2, 1, 2, 2], 3, patch, 256)
        coarse = [PatchEncoder([2, 32, 32, 64, 64], [1, 2, 2, 2], 5, patch, 128)
                  for _ in range(scales - 1)]
        self.encoders = nn.ModuleList([fine, *coarse])  # P1, P2, P3
        self.out_features = 256 + 128 * (scales - 1)  # 512
        self.norm = (nn.LayerNorm(self.out_features, elementwise_affine=False) if norm
                     else nn.Identity())
        self.where = nn.Sequential(nn.Linear(2, 256), nn.ReLU(), nn.Linear(256, self.out_features))

        self.coarse: GroupedEncoders | None = None
        """P2 and P3 fused into one grouped stack (:meth:`fuse`, inference only), else None."""

    def fuse(self) -> GlimpseNetwork:
        """Run the coarse encoders P2, P3 as one :class:`GroupedEncoders` (in place; for inference).

        Halves the convolution calls of the coarse scales. The fused weights
        are copies taken now: call it after training, on a model that is not
        trained further (its separate encoders and state-dict keys stay;
        :meth:`unfuse` undoes it).
        """
        if len(self.encoders) > 2:
            self.coarse = GroupedEncoders(list(self.encoders[1:]))
        return self

    def unfuse(self) -> GlimpseNetwork:
        self.coarse = None
        return self

    def encode(self, patches: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        """``patches [B, scales, 2, p, p]``, ``l [B, 2]`` -> ``g [B, 512]``."""
        if self.coarse is not None:
            what = torch.cat([self.encoders[0](patches[:, 0]), self.coarse(patches[:, 1:])], dim=1)
        else:
            what = torch.cat([enc(patches[:, k]) for k, enc in enumerate(self.encoders)], dim=1)
        return self.norm(what) * self.where(l)

    def look(self, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        """``pair [B, 2, H, W]``, ``l [K B, 2]`` -> ``g [K B, 512]`` (patches read from the unpadded
        pair; rows ``b K .. b K + K - 1`` look at pair ``b``)."""
        return self.encode(self.sensor(pair, l), l)

    def forward(self, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        """The same as :meth:`look`."""
        return self.look(pair, l)
