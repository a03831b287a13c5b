"""Does a model measure the motion between its two frames, or recognise the place?

Every training pair of a run (that has a frame t+2) is predicted four ways (:func:`probe`):
as it is (frames t, t+1), skipped (t, t+2: twice the motion), static (frame t twice: no
motion) and swapped (t+1, t: the inverse motion, about the negated forward step). A model
that measures motion follows the true forward step of each; one that recognises places
predicts all four alike. ``scripts/motion_probe.py`` prints the table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..data.cache import build_cache
from ..data.dataset import PairDataset
from ..data.preprocess import PreprocessSettings
from ..data.splits import get_split
from ..loading import load_model
from ..model.inference import infer_batch

__all__ = ["WAYS", "probe"]

WAYS = ("plain", "skipped", "static", "swapped")
FORWARD = 5  # z of (roll, pitch, yaw, x, y, z)


def _pair_and_truth(ds: PairDataset, i: int, way: str) -> tuple[torch.Tensor, np.ndarray]:
    """Pair ``i`` shown ``way``, and its true unnormalised target."""
    flags = {"plain": {}, "skipped": {"skipped": True}, "static": {"static": True}, "swapped": {"reversed": True}}[way]
    pair, _ = ds.item(i, **flags)
    return pair, ds.raw_target(i, **flags)


@torch.no_grad()
def probe(run: Path, data: Path, checkpoint: str = "last.pt",
          cache_dir: Path | None = None) -> dict[str, tuple[float, float]]:
    """``{way: (mean true forward motion, mean predicted forward motion)}`` over the training
    pairs of ``run`` (a ``ramvo train`` folder or a checkpoint file; its split names the drives)."""
    loaded = load_model(run if run.is_file() else run / "checkpoints" / checkpoint)
    settings = loaded.settings or PreprocessSettings(width=loaded.config.width, height=loaded.config.height)
    seqs = [build_cache(data, n, cache_dir=cache_dir, settings=settings, progress=False)
            for n in get_split(loaded.state["split"], data).train]
    ds = PairDataset(seqs, loaded.image_stats, loaded.target_stats)
    index = [i for i in range(len(ds)) if ds.can_skip(i)]
    res = {}
    for way in WAYS:
        pred, true = [], []
        for start in range(0, len(index), 32):
            items = [_pair_and_truth(ds, i, way) for i in index[start : start + 32]]
            out, _ = infer_batch(loaded.model, torch.stack([p for p, _ in items]))
            pred.append(loaded.target_stats.denormalize(out.pose.double().numpy())[:, FORWARD])
            true.append(np.array([t[FORWARD] for _, t in items]))
        res[way] = (float(np.mean(np.concatenate(true))), float(np.mean(np.concatenate(pred))))
    return res
