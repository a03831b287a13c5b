"""Where RAM-VO's batch-1 latency goes in onnxruntime: the parts as their own graphs.

Exports ppo-256 (or the config named on the command line) whole and in three
parts, each as its own ONNX graph run by onnxruntime with the same threads:

* ``encoders``: the 3 patch CNNs (P1, P2, P3, with their FC layers) on 8
  glimpses of batch 1, nothing else: the convolutions' share;
* ``sensor``: the 8 patch reads (window, crops, pooling) from a full pair;
* ``core``: the 2 LSTM cells, the locator, the baseliner and the regressor
  over 8 steps;
* ``full``: the exported model, as ``ramvo export`` writes it.

Each part is timed in its own block (median of 200 calls after 30 warm-up
calls, a short pause between blocks: interleaving several sessions in one
process lets their spinning thread pools slow each other down).

    python benchmarks/ort_parts.py              # ppo-256, 2 threads
    python benchmarks/ort_parts.py ppo-1024 1   # config, threads
"""

from __future__ import annotations

import io
import statistics
import sys
import time
import warnings

import onnxruntime as ort
import torch
import torch.nn as nn

from ramvo.configs import get_config
from ramvo.model.factory import build_model
from ramvo.model.inference import Inference


class Encoders(nn.Module):
    """The patch CNNs on ``patches [T, scales, 2, p, p]``, one glimpse (batch 1) at a time."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        encoders = self.model.glimpse.encoders
        return torch.cat([torch.cat([enc(patches[t:t + 1, k]) for k, enc in enumerate(encoders)], 1)
                          for t in range(patches.shape[0])])


class Sensor(nn.Module):
    """The glimpse sensor at ``l [T, 2]`` on one pair ``[1, 2, H, W]``."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, pair: torch.Tensor, l: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.model.glimpse.sensor(pair, l[t:t + 1]) for t in range(l.shape[0])])


class CoreAndHeads(nn.Module):
    """The core over ``g [T, 512]`` (batch 1), the locator and baseliner after each step but the
    last, the regressor at the end."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.model
        state = m.core.initial_state(g[:1])
        heads = []
        for t in range(g.shape[0]):
            h, state = m.core(g[t:t + 1], state)
            if t < g.shape[0] - 1:
                mean, std = m.locator(h)
                heads.append(mean + std + m.baseliner(h)[:, None])
        return m.regressor(h), torch.cat(heads)


def session(module: nn.Module, inputs: tuple[torch.Tensor, ...], names: list[str],
            threads: int) -> ort.InferenceSession:
    buffer = io.BytesIO()
    with warnings.catch_warnings():  # the tracer's notes on Python ints taken from shapes
        warnings.simplefilter("ignore")
        torch.onnx.export(module, inputs, buffer, input_names=names, opset_version=17, dynamo=False)
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    options.log_severity_level = 3
    return ort.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])


def median_ms(run: object, warmup: int = 30, runs: int = 200) -> float:
    for _ in range(warmup):
        run()  # type: ignore[operator]
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        run()  # type: ignore[operator]
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main(config: str = "ppo-256", threads: int = 2) -> None:
    torch.manual_seed(0)
    cfg = get_config(config)
    model = build_model(cfg).eval()
    T = cfg.glimpses
    g = torch.Generator().manual_seed(0)
    pair = torch.randn(1, 2, cfg.height, cfg.width, generator=g)
    parts = {
        "encoders": (Encoders(model), (torch.randn(T, cfg.scales, 2, cfg.patch, cfg.patch, generator=g),),
                     ["patches"]),
        "sensor": (Sensor(model), (pair, torch.rand(T, 2, generator=g) * 2 - 1), ["pair", "l"]),
        "core": (CoreAndHeads(model), (torch.randn(T, 512, generator=g),), ["g"]),
        "full": (Inference(model), (pair,), ["pair"]),
    }
    print(f"# {config}, batch 1, {threads} thread(s), onnxruntime {ort.__version__}; "
          "median of 200 calls per part")
    total = 0.0
    for name, (module, inputs, names) in parts.items():
        s = session(module, inputs, names, threads)
        feeds = {n: x.numpy() for n, x in zip(names, inputs)}
        time.sleep(0.5)
        ms = median_ms(lambda: s.run(None, feeds))
        if name != "full":
            total += ms
        print(f"{name:9s} {ms:7.2f} ms")
    print(f"{'parts':9s} {total:7.2f} ms (sum)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "ppo-256", int(sys.argv[2]) if len(sys.argv) > 2 else 2)
