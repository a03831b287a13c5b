"""What prediction writes beside the trajectory: glimpse locations, predicted uncertainty,
and the per-pair record of the epipolar engine. Every file is written atomically (a temp
file renamed), so an interrupted run leaves nothing half-written.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np
import torch

from .fileio import atomic_open
from .model.glimpse import location_to_pixels

__all__ = ["write_glimpses", "write_sigma", "write_pairs", "tum_stamps"]


def write_glimpses(path: str | os.PathLike[str], locations: np.ndarray, height: int, width: int) -> None:
    """CSV of glimpse locations ``[P, T, 2]``: normalised (x, y) in [-1, 1] and the pixel centres
    in the model's ``height x width`` input (``pair,glimpse,x,y,px,py``)."""
    px = location_to_pixels(torch.as_tensor(locations), height, width).numpy()
    with atomic_open(path) as fh:
        fh.write("pair,glimpse,x,y,px,py\n")
        for i in range(locations.shape[0]):
            for t in range(locations.shape[1]):
                x, y = locations[i, t]
                fh.write(f"{i},{t},{x:.6f},{y:.6f},{px[i, t, 0]:.1f},{px[i, t, 1]:.1f}\n")


def write_sigma(path: str | os.PathLike[str], sigma: np.ndarray) -> None:
    """CSV of the predicted standard deviations ``[P, 6]`` of each pair's relative pose
    (radians, metres: ``pair,roll,pitch,yaw,x,y,z``)."""
    with atomic_open(path) as fh:
        fh.write("pair,roll,pitch,yaw,x,y,z\n")
        for i, row in enumerate(sigma):
            fh.write(f"{i}," + ",".join(f"{v:.6g}" for v in row) + "\n")


def write_pairs(path: str | os.PathLike[str], columns: dict[str, Sequence[object]]) -> None:
    """CSV with one row a frame pair and the given columns (equal lengths)."""
    names = list(columns)
    n = len(columns[names[0]]) if names else 0
    with atomic_open(path) as fh:
        fh.write("pair," + ",".join(names) + "\n")
        for i in range(n):
            cells = []
            for name in names:
                v = columns[name][i]
                cells.append(f"{v:.6g}" if isinstance(v, (float, np.floating)) else str(v))
            fh.write(f"{i}," + ",".join(cells) + "\n")


def tum_stamps(indices: np.ndarray, times: np.ndarray | None, fps: float) -> np.ndarray:
    """TUM time stamps of the poses of frames ``indices``: the frames' own ``times`` when known,
    else ``index / fps`` rounded to the microsecond."""
    idx = np.asarray(indices, dtype=np.int64)
    if times is not None:
        return np.asarray(times, dtype=np.float64)[idx]
    return np.round(idx / float(fps), 6)
