"""One hybrid training step of ppo-256 (batch 32) with the patch CNNs' ReLUs out of
place and in place, interleaved in one process, the order alternating per round.

    python benchmarks/ab_train_relu.py [--rounds 8] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn as nn

from ramvo.bench import TrainStep
from ramvo.configs import get_config
from ramvo.model.factory import build_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = get_config("ppo-256")
    torch.manual_seed(0)
    model = build_model(cfg).to(memory_format=torch.channels_last)
    step = TrainStep(model, cfg)
    x = torch.randn(32, 2, cfg.height, cfg.width).contiguous(memory_format=torch.channels_last)
    y = torch.randn(32, 6)
    relus = [m for m in model.glimpse.encoders.modules() if isinstance(m, nn.ReLU)]
    times: dict[bool, list[float]] = {False: [], True: []}
    for inplace in (False, True):  # warm-up
        for r in relus:
            r.inplace = inplace
        step(x, y)
    for i in range(args.rounds):
        for inplace in ((True, False) if i % 2 else (False, True)):
            for r in relus:
                r.inplace = inplace
            t = time.perf_counter()
            step(x, y)
            times[inplace].append(time.perf_counter() - t)
    for inplace, ts in times.items():
        print(f"in place {inplace}: median {statistics.median(ts):.3f} s per step")


if __name__ == "__main__":
    main()
