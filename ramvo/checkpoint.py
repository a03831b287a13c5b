"""Checkpoints: complete, versioned, atomic, and never able to run code.

A checkpoint is a plain dictionary of tensors, numbers, strings, lists and
dicts, saved with :func:`torch.save` to a temporary file and renamed, and
loaded only with ``torch.load(..., weights_only=True)``: a file that contains
pickled Python objects is refused instead of executed.

Keys (format version 1)::

    format_version  int       FORMAT_VERSION
    kind            str       "ramvo-checkpoint"
    config          dict      RamvoConfig.to_dict()
    model           dict      model.state_dict()
    opt_sup         dict      supervised optimizer state (glimpse, core, regressor)
    opt_rl          dict|None RL optimizer state (locator, baseliner)
    ppo_memory      dict|None replay memory tensors
    image_stats     dict      {"mean": float, "std": float}
    target_stats    dict      {"mean": [6], "std": [6]}
    epoch           int       epochs completed
    batch           int       batches completed inside the current epoch
    step            int       supervised updates so far
    best            dict      {"metric": str, "value": float | None, "epoch": int}
    rng             dict      torch / numpy / python RNG states
    history         list      per-epoch metric dicts
    preprocess      dict      PreprocessSettings.to_dict() (how frames become inputs)
    camera          dict|None the training frames' camera at their original size,
                              ramvo.data.camera.Camera.to_dict() (fx, fy, cx, cy, width, height)
    fps             float     the training frames' rate (frames per second)

Checkpoints written before ``camera`` and ``fps`` existed lack them; prediction then
assumes KITTI 00's camera at 10 Hz (:class:`ramvo.predict.Odometry`).
"""

from __future__ import annotations

import io
import os
import pickle
import re
from pathlib import Path
from typing import Any

from .errors import CheckpointError, first_line
from .fileio import atomic_path

FORMAT_VERSION = 1
KIND = "ramvo-checkpoint"
REQUIRED_KEYS = ("format_version", "kind", "config", "model", "image_stats", "target_stats")


def save_checkpoint(path: str | os.PathLike[str], state: dict[str, Any]) -> Path:
    """Write ``state`` atomically to ``path`` (temp file in the same folder + rename)."""
    import torch

    state = {"format_version": FORMAT_VERSION, "kind": KIND, **state}
    target = Path(path)
    with atomic_path(target) as tmp:
        torch.save(state, tmp)
    return target


def load_checkpoint(path: str | os.PathLike[str], map_location: str = "cpu") -> dict[str, Any]:
    """Load and validate a checkpoint; raise :class:`CheckpointError` with a clear reason."""
    import torch

    p = Path(path)
    if not p.exists():
        raise CheckpointError(f"checkpoint {p} does not exist (give a .pt file written by `ramvo train`)")
    if p.is_dir():
        raise CheckpointError(f"checkpoint {p} is a folder; give a file such as {p / 'checkpoints' / 'best.pt'}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {p}: {exc.strerror or exc}") from None
    try:
        state = torch.load(io.BytesIO(data), map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        msg = str(exc)
        found = re.search(r"Unsupported global: GLOBAL (\S+)", msg)
        if found:
            raise CheckpointError(
                f"refused checkpoint {p}: it contains a pickled Python object ({found.group(1)}) that could run "
                "code; ramvo loads only plain tensors and numbers (weights_only=True)"
            ) from None
        raise CheckpointError(f"checkpoint {p} is not a ramvo checkpoint (unreadable or damaged file)") from None
    except Exception as exc:  # noqa: BLE001 - torch raises many types for garbage input
        first = first_line(exc)
        raise CheckpointError(f"checkpoint {p} is not a ramvo checkpoint (unreadable: {first})") from None
    if not isinstance(state, dict) or state.get("kind") != KIND:
        raise CheckpointError(f"{p} is a torch file but not a ramvo checkpoint (no kind={KIND!r})")
    version = state.get("format_version")
    if not isinstance(version, int):
        raise CheckpointError(f"checkpoint {p} has no format version")
    if version > FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {p} has format version {version}, newer than this ramvo ({FORMAT_VERSION}); "
            "upgrade ramvo to read it"
        )
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {p} lacks {', '.join(missing)}; it is incomplete or damaged")
    return state


def rng_state() -> dict[str, Any]:
    """The RNG states of torch, numpy and Python, as weights_only-safe values."""
    import random

    import numpy as np
    import torch

    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": _python_state_to_list(random.getstate()),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` saved."""
    import random

    import numpy as np
    import torch

    torch.set_rng_state(state["torch"])
    npk = state["numpy"]
    np.random.set_state(
        ("MT19937", npk["keys"].numpy().astype(np.uint32), npk["pos"], npk["has_gauss"], npk["cached_gaussian"])
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def _python_state_to_list(st: tuple) -> list:
    version, internal, gauss = st
    return [version, list(internal), gauss]


#: What a deployable checkpoint keeps (no optimizer, memory or RNG state).
INFERENCE_KEYS = ("config", "model", "image_stats", "target_stats", "preprocess", "camera", "fps", "epoch", "step",
                  "best", "split", "history", "calibration", "blend", "soup")


def strip_checkpoint(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> Path:
    """Write a copy of ``src`` with only what prediction needs (a few MB for ppo-256)."""
    state = load_checkpoint(src)
    slim = {k: state[k] for k in INFERENCE_KEYS if k in state}
    return save_checkpoint(dst, slim)
