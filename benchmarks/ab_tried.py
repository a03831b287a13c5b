"""The A/B measurements behind the "no" rows of benchmarks/README.md's "What was tried" table.

Each experiment builds ppo-256 (seed 0, 2 threads) and times variants in one
process, calls interleaved and the order alternated (onnxruntime sessions are
timed one block at a time: their spinning thread pools slow each other down).

    python benchmarks/ab_tried.py                 # every experiment
    python benchmarks/ab_tried.py adam first-conv  # some of them

Experiments: ort-options (denormals-as-zero, ORT_ENABLE_EXTENDED), inductor (torch.compile with
freezing, batch 1), onednn-fusion (TorchScript with oneDNN Graph fusion),
compile-train (torch.compile of the patch encoders in training), adam (fused
and foreach Adam), first-conv (the 2-channel first convolutions' weight gradient
as unfold + matmul), batched-encoders (the 8 glimpses' encoders as one batch).
"""

from __future__ import annotations

import statistics
import sys
import time
import warnings
from typing import Any, Callable

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ramvo.configs import get_config
from ramvo.export import OnnxModel, onnx_bytes
from ramvo.model.factory import build_model
from ramvo.model.inference import Inference
from ramvo.train.step import HybridStep

THREADS = 2
CFG = get_config("ppo-256")


def model(train: bool = False) -> nn.Module:
    torch.manual_seed(0)
    m = build_model(CFG)
    return m.train() if train else m.eval()


def interleaved(variants: dict[str, Callable[[], Any]], runs: int, warmup: int = 2) -> dict[str, float]:
    """Median ms of each variant, calls interleaved and the order alternated."""
    for run in variants.values():
        for _ in range(warmup):
            run()
    times: dict[str, list[float]] = {name: [] for name in variants}
    for k in range(runs):
        for name, run in (list(variants.items()) if k % 2 else list(variants.items())[::-1]):
            t = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t)
    return {name: round(1000 * statistics.median(ts), 2) for name, ts in times.items()}


def blocks(variants: dict[str, Callable[[], Any]], runs: int = 200, rounds: int = 3) -> dict[str, float]:
    """Median ms of each variant timed in blocks of ``runs`` calls, ``rounds`` alternating rounds."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for r in range(rounds):
        for name, run in (list(variants.items()) if r % 2 == 0 else list(variants.items())[::-1]):
            time.sleep(0.3)
            for _ in range(20):
                run()
            for _ in range(runs):
                t = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t)
    return {name: round(1000 * statistics.median(ts), 2) for name, ts in times.items()}


def _session(graph: bytes, entries: dict[str, str] | None = None, extended: bool = False) -> Any:
    import onnxruntime as ort

    o = ort.SessionOptions()
    o.intra_op_num_threads, o.inter_op_num_threads, o.log_severity_level = THREADS, 1, 3
    o.graph_optimization_level = (ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED if extended
                                  else ort.GraphOptimizationLevel.ORT_ENABLE_ALL)
    for key, value in (entries or {}).items():
        o.add_session_config_entry(key, value)
    return ort.InferenceSession(graph, o, providers=["CPUExecutionProvider"])


def ort_options() -> dict[str, float]:
    graph = onnx_bytes(model())
    x = np.random.default_rng(0).standard_normal((1, 2, CFG.height, CFG.width), dtype=np.float32)
    sessions = {"default": _session(graph), "denormals-as-zero": _session(graph, {"session.set_denormal_as_zero": "1"}),
                "ORT_ENABLE_EXTENDED": _session(graph, extended=True)}
    return blocks({k: (lambda s=s: s.run(None, {"pair": x})) for k, s in sessions.items()})


def inductor() -> dict[str, float]:
    import torch._inductor.config as inductor_config

    inductor_config.freezing = True
    m = model()
    d = Inference(m).eval()
    x = torch.randn(1, 2, CFG.height, CFG.width)
    t0 = time.time()
    with torch.no_grad():
        compiled = torch.compile(d)
        diff = float((compiled(x)[0] - d(x)[0]).abs().max())
        compile_s = time.time() - t0
        onnx = OnnxModel.from_model(m, threads=THREADS)
        result = blocks({"inductor": lambda: compiled(x), "onnxruntime": lambda: onnx(x)})
    return {**result, "compile s": round(compile_s, 1), "max diff": diff}


def onednn_fusion() -> dict[str, Any]:
    d = Inference(model()).eval()
    x = torch.randn(1, 2, CFG.height, CFG.width)
    torch.jit.enable_onednn_fusion(True)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frozen = torch.jit.freeze(torch.jit.trace(d, x, check_trace=False))
            for _ in range(5):
                frozen(x)
            return blocks({"torchscript+onednn": lambda: frozen(x)})
    except RuntimeError as exc:
        return {"fails": str(exc).splitlines()[-1][:120]}
    finally:
        torch.jit.enable_onednn_fusion(False)


def _step(compile_encoders: bool = False, adam: dict[str, bool] | None = None) -> HybridStep:
    m = model(train=True)
    if compile_encoders:
        for encoder in m.glimpse.encoders:
            encoder.compile()
    step = HybridStep(m, CFG)
    if adam is not None:
        step.opt_sup = torch.optim.Adam(step.sup_params, lr=CFG.lr, **adam)
        step.opt_rl = torch.optim.Adam(step.opt_rl.param_groups, **adam)
    return step


def _batch() -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return torch.randn(32, 2, CFG.height, CFG.width, generator=g), torch.randn(32, 6, generator=g)


def compile_train() -> dict[str, float]:
    x, y = _batch()
    steps = {"eager": _step(), "compiled encoders": _step(compile_encoders=True)}
    return interleaved({k: (lambda s=s: s(x, y, True)) for k, s in steps.items()}, runs=16)


def adam() -> dict[str, float]:
    x, y = _batch()
    steps = {"default": _step(), "foreach": _step(adam={"foreach": True}), "fused": _step(adam={"fused": True})}
    out = interleaved({k: (lambda s=s: s(x, y, True)) for k, s in steps.items()}, runs=12)
    for name, step in steps.items():
        for p in step.sup_params:
            p.grad = torch.randn_like(p)
        out[f"{name}: supervised Adam step"] = interleaved({"s": step.opt_sup.step}, runs=20)["s"]
    return out


class _Im2colConv(torch.autograd.Function):
    """A convolution whose input needs no gradient, with the weight gradient as unfold + matmul."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, pad: int) -> torch.Tensor:
        ctx.save_for_backward(x, w)
        ctx.pad = pad
        return F.conv2d(x, w, b, padding=pad)

    @staticmethod
    def backward(ctx: Any, gy: torch.Tensor) -> tuple[None, torch.Tensor, torch.Tensor, None]:
        x, w = ctx.saved_tensors
        B, C, H, W = x.shape
        cols = F.unfold(x, w.shape[-1], padding=ctx.pad).transpose(1, 2).reshape(B * H * W, -1)
        g = gy.permute(0, 2, 3, 1).reshape(B * H * W, w.shape[0])
        return None, (g.t() @ cols).reshape(w.shape), g.sum(0), None


def first_conv() -> dict[str, float]:
    out = {}
    for k in (3, 5):
        conv = nn.Conv2d(2, 32, k, padding=k // 2)
        w = conv.weight.detach().clone().contiguous(memory_format=torch.channels_last).requires_grad_()
        x = torch.randn(32, 2, CFG.patch, CFG.patch).contiguous(memory_format=torch.channels_last)

        def onednn() -> None:
            F.relu(F.conv2d(x, w, conv.bias, padding=k // 2)).sum().backward()

        def im2col() -> None:
            F.relu(_Im2colConv.apply(x, w, conv.bias, k // 2)).sum().backward()

        for name, ms in interleaved({"oneDNN": onednn, "unfold+matmul": im2col}, runs=30).items():
            out[f"{k}x{k} {name}"] = ms
    return out


def batched_encoders() -> dict[str, float]:
    encoders = model(train=True).glimpse.encoders
    p = torch.randn(CFG.glimpses, 32, CFG.scales, 2, CFG.patch, CFG.patch)

    def separate() -> None:
        sum(torch.cat([e(p[t][:, k]) for k, e in enumerate(encoders)], 1).sum() for t in range(len(p))).backward()

    def batched() -> None:
        q = p.flatten(0, 1)
        torch.cat([e(q[:, k]) for k, e in enumerate(encoders)], 1).sum().backward()

    return interleaved({"8 batches of 32": separate, "1 batch of 256": batched}, runs=10)


EXPERIMENTS: dict[str, Callable[[], dict[str, Any]]] = {
    "ort-options": ort_options, "inductor": inductor,
    "onednn-fusion": onednn_fusion, "compile-train": compile_train, "adam": adam,
    "first-conv": first_conv, "batched-encoders": batched_encoders,
}


if __name__ == "__main__":
    torch.set_num_threads(THREADS)
    names = sys.argv[1:] or list(EXPERIMENTS)
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        sys.exit(f"ab_tried.py: unknown experiment(s) {', '.join(unknown)}; choose from {', '.join(EXPERIMENTS)}")
    for name in names:
        print(f"{name}: {EXPERIMENTS[name]()}", flush=True)
