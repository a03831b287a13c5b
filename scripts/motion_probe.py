"""Does a model measure the motion between its two frames, or recognise the place?

Every training pair of a run (that has a frame t+2) is predicted four ways: as it is
(frames t, t+1), skipped (t, t+2: twice the motion), static (frame t twice: no motion) and
swapped (t+1, t: the inverse motion, about the negated forward step). A model that measures
motion follows the true forward step of each; one that recognises places predicts all four
alike.

    python scripts/motion_probe.py RUN_DIR [RUN_DIR ...] --data $RAMVO_KITTI [--checkpoint last.pt] [--cache DIR]

Each RUN_DIR is a ``ramvo train`` output or a checkpoint file (the bundled weights, say); the
checkpoint's split names the training drives.
Prints a Markdown table: the mean true and predicted forward motion (z, metres) of each way.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from ramvo.checkpoint import load_checkpoint
from ramvo.configs import RamvoConfig
from ramvo.data.cache import build_cache
from ramvo.data.dataset import PairDataset
from ramvo.data.preprocess import ImageStats, PreprocessSettings
from ramvo.data.splits import get_split
from ramvo.data.targets import TargetStats
from ramvo.model.factory import build_model
from ramvo.model.inference import infer_batch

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
    """``{way: (mean true forward motion, mean predicted forward motion)}`` over the training pairs."""
    state = load_checkpoint(run if run.is_file() else run / "checkpoints" / checkpoint)
    model = build_model(RamvoConfig.from_dict(state["config"]))
    model.load_state_dict(state["model"])
    model.eval()
    stats = TargetStats.from_dict(state["target_stats"])
    settings = PreprocessSettings.from_dict(state["preprocess"])
    seqs = [build_cache(data, n, cache_dir=cache_dir, settings=settings, progress=False)
            for n in get_split(state["split"], data).train]
    ds = PairDataset(seqs, ImageStats.from_dict(state["image_stats"]), stats)
    index = [i for i in range(len(ds)) if ds.can_skip(i)]
    res = {}
    for way in WAYS:
        pred, true = [], []
        for start in range(0, len(index), 32):
            items = [_pair_and_truth(ds, i, way) for i in index[start : start + 32]]
            out, _ = infer_batch(model, torch.stack([p for p, _ in items]))
            pred.append(stats.denormalize(out.pose.double().numpy())[:, FORWARD])
            true.append(np.array([t[FORWARD] for _, t in items]))
        res[way] = (float(np.mean(np.concatenate(true))), float(np.mean(np.concatenate(pred))))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--checkpoint", default="last.pt")
    ap.add_argument("--cache", type=Path, default=None, help="preprocessed-frame cache (default: ramvo's)")
    args = ap.parse_args()
    print("| run | " + " | ".join(f"{w}: true / predicted z (m)" for w in WAYS) + " |")
    print("|---|" + "---|" * len(WAYS))
    for run in args.runs:
        r = probe(run, args.data, args.checkpoint, args.cache)
        print(f"| {run} | " + " | ".join(f"{r[w][0]:+.3f} / {r[w][1]:+.3f}" for w in WAYS) + " |")


if __name__ == "__main__":
    main()
