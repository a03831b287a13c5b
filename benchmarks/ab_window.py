"""The glimpse window as slices (CPU eager) against the traceable gather, A/B in one process.

Two identical ppo-256 models, one reading its patches with
``GlimpseSensor.window_gather`` (the route the ONNX graph takes), one with
``window_slices`` (what eager mode on the CPU takes): the window alone at
batch 32, the eager batch-1 forward and the full hybrid training step at
batch 32, calls interleaved and the order alternated.

    python benchmarks/ab_window.py
"""

from __future__ import annotations

import statistics
import time
from typing import Callable

import torch

from ramvo.configs import get_config
from ramvo.model.factory import build_model
from ramvo.train.step import HybridStep


def ab(variants: dict[str, Callable[[], object]], runs: int) -> dict[str, float]:
    for run in variants.values():
        run()
    times: dict[str, list[float]] = {name: [] for name in variants}
    for k in range(runs):
        for name, run in (list(variants.items()) if k % 2 else list(variants.items())[::-1]):
            t = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t)
    return {name: 1000 * statistics.median(ts) for name, ts in times.items()}


def main() -> None:
    torch.set_num_threads(2)
    cfg = get_config("ppo-256")
    models = {}
    for route in ("gather", "slices"):
        torch.manual_seed(0)
        models[route] = build_model(cfg)
    models["gather"].glimpse.sensor.window = models["gather"].glimpse.sensor.window_gather
    g = torch.Generator().manual_seed(0)
    batch = torch.randn(32, 2, cfg.height, cfg.width, generator=g)
    pose = torch.randn(32, 6, generator=g)
    l = torch.rand(32, 2, generator=g) * 2 - 1
    one = batch[:1].clone()

    sensors = {route: m.glimpse.sensor for route, m in models.items()}
    print("window, batch 32 (ms):", ab({r: (lambda s=s: s.window(batch, l)) for r, s in sensors.items()}, 100))
    for m in models.values():
        m.eval()

    def infer(m: torch.nn.Module) -> Callable[[], object]:
        def run() -> object:
            with torch.inference_mode():
                return m(one, deterministic=True)
        return run

    print("eager forward, batch 1 (ms):", ab({r: infer(m) for r, m in models.items()}, 100))
    steps = {r: HybridStep(m.train(), cfg) for r, m in models.items()}
    print("training step, batch 32 (ms):",
          ab({r: (lambda s=s: s(batch, pose, True)) for r, s in steps.items()}, 20))


if __name__ == "__main__":
    main()
