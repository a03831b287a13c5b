"""The glimpse window as one slice per patch against the library's batched gather, A/B.

``GlimpseSensor.window`` gathers the largest patch of every pair of a batch
with one index grid and a mask. The variant here copies each patch's part
inside the image into a zeroed buffer, one Python iteration per pair. Both
give bitwise the same patches (checked first). Two identical ppo-256
models, one patched with the variant: the window alone at batch 32, the eager
batch-1 forward and the full hybrid training step at batch 32, calls
interleaved and the order alternated.

    python benchmarks/ab_window.py
"""

from __future__ import annotations

from types import MethodType
from typing import Callable

import torch
from ab_tried import interleaved  # beside this script

from ramvo.configs import get_config
from ramvo.model.factory import build_model
from ramvo.model.glimpse import GlimpseSensor, location_to_pixels
from ramvo.train.step import HybridStep


def window_slices(self: GlimpseSensor, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
    """``GlimpseSensor.window`` as one rectangular copy per patch."""
    height, width = pair.shape[-2], pair.shape[-1]
    S, m = self.sizes[-1], self.margin
    centres = location_to_pixels(l.detach().clamp(-1.0, 1.0), height, width, round=True).tolist()
    out = pair.new_zeros(pair.shape[0], pair.shape[1], S, S)
    for b, (col, row) in enumerate(centres):
        r0, c0 = row - m, col - m  # the patch's top-left pixel, may lie outside the image
        top, bottom = max(r0, 0), min(r0 + S, height)
        left, right = max(c0, 0), min(c0 + S, width)
        if bottom > top and right > left:
            out[b, :, top - r0:bottom - r0, left - c0:right - c0] = pair[b, :, top:bottom, left:right]
    return out


def main() -> None:
    torch.set_num_threads(2)
    cfg = get_config("ppo-256")
    models = {}
    for route in ("gather", "slices"):
        torch.manual_seed(0)
        models[route] = build_model(cfg)
    sensor = models["slices"].glimpse.sensor
    sensor.window = MethodType(window_slices, sensor)
    g = torch.Generator().manual_seed(0)
    batch = torch.randn(32, 2, cfg.height, cfg.width, generator=g)
    pose = torch.randn(32, 6, generator=g)
    l = torch.rand(32, 2, generator=g) * 2.6 - 1.3  # some centres off the image
    one = batch[:1].clone()
    sensors = {route: m.glimpse.sensor for route, m in models.items()}
    assert torch.equal(sensors["gather"].window(batch, l), sensors["slices"].window(batch, l))

    print("window, batch 32 (ms):", interleaved({r: (lambda s=s: s.window(batch, l)) for r, s in sensors.items()}, 100))
    for m in models.values():
        m.eval()

    def infer(m: torch.nn.Module) -> Callable[[], object]:
        def run() -> object:
            with torch.inference_mode():
                return m.infer(one)
        return run

    print("eager forward, batch 1 (ms):", interleaved({r: infer(m) for r, m in models.items()}, 100))
    steps = {r: HybridStep(m.train(), cfg) for r, m in models.items()}
    print("training step, batch 32 (ms):",
          interleaved({r: (lambda s=s: s(batch, pose, True)) for r, s in steps.items()}, 20))


if __name__ == "__main__":
    main()
