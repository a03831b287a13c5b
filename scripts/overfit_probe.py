"""Can the network learn to compare its two frames at all? Fit the supervised part of a
config (no reinforcement learning) to a few real pairs, each also played backwards, for
many steps, and watch whether the predicted forward motion of a pair and of its reversal
come apart.

Reversal is the test: a pair and its reversal start from the same two images, so only
the order of the frames tells their targets apart. The loss of a model that does not
compare the frames stays at the mean predictor's level. The loss is measured on all the
pairs as the model predicts (its ``infer``).

    python scripts/overfit_probe.py --data $RAMVO_KITTI [--seq 00] [--pairs 64] [--steps 300]
        [--config anchored-256] [--set key=value ...] [--input frames|difference]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ramvo.configs import get_config
from ramvo.data.cache import build_cache
from ramvo.data.dataset import PairDataset, stats_from_sequences
from ramvo.data.preprocess import PreprocessSettings
from ramvo.model.factory import build_model
from ramvo.model.inference import infer_batch
from ramvo.train.losses import supervised_loss
from ramvo.train.step import HybridStep

FORWARD = 5  # z of (roll, pitch, yaw, x, y, z)


def _read_differences(model: torch.nn.Module) -> None:
    """Make the glimpse encoders read (patch of frame t, patch of t+1 minus patch of t)."""
    glimpse = model.glimpse
    encode = glimpse.encode

    def encode_differences(patches: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        first, second = patches[:, :, 0], patches[:, :, 1]
        return encode(torch.stack([first, second - first], dim=2), l)

    glimpse.encode = encode_differences


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--seq", default="00")
    ap.add_argument("--pairs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--config", default="anchored-256")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--input", choices=("frames", "difference"), default="frames",
                    help="what the glimpse encoders read: the two frames' patches (the model's), or, "
                    "for this probe only, the first frame's patch and the second minus the first")
    args = ap.parse_args()
    cfg = get_config(args.config, ["rl=none", "rollouts=1", *args.overrides])
    torch.manual_seed(cfg.seed)
    seq = build_cache(args.data, args.seq, settings=PreprocessSettings(width=cfg.width, height=cfg.height),
                      progress=False)
    image_stats, target_stats = stats_from_sequences([seq], reverse=True)
    ds = PairDataset([seq], image_stats, target_stats, reverse=True)
    index = np.linspace(0, len(ds) - 1, args.pairs).round().astype(int).tolist()
    model = build_model(cfg)
    if args.input == "difference":
        _read_differences(model)
    step = HybridStep(model, cfg)
    # every pair both ways: the same images, opposite motions
    pairs, targets = zip(*[ds.item(i, reversed=r) for i in index for r in (False, True)])
    pairs_t, targets_t = torch.stack(pairs), torch.stack(targets)
    mean_loss = float(supervised_loss(torch.zeros_like(targets_t), targets_t, cfg.rot_weight)[0].mean())
    print(f"config {cfg.name} {' '.join(args.overrides)}, input {args.input}: {len(index)} pairs of {args.seq} and their reversals, "
          f"batch {cfg.batch_size}, lr {cfg.lr}; the mean predictor's loss {mean_loss:.3f}")
    print("| step | loss on the pairs | forward (m): true plain / predicted plain / predicted reversed | seconds |")
    print("|---|---|---|---|")
    t0 = time.monotonic()
    g = torch.Generator().manual_seed(0)
    for k in range(1, args.steps + 1):
        pick = torch.randperm(len(pairs_t), generator=g)[: cfg.batch_size]
        step(pairs_t[pick], targets_t[pick], False)
        if k % args.every == 0 or k == args.steps:
            model.eval()
            with torch.no_grad():
                out, _ = infer_batch(model, pairs_t)
                loss = float(supervised_loss(out.pose, targets_t, cfg.rot_weight)[0].mean())
            model.train()
            z = target_stats.denormalize(out.pose.double().numpy())[:, FORWARD]
            true = target_stats.denormalize(targets_t[0::2].double().numpy())[:, FORWARD]
            print(f"| {k} | {loss:.3f} | {true.mean():+.3f} / {z[0::2].mean():+.3f} / {z[1::2].mean():+.3f} "
                  f"| {time.monotonic() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
