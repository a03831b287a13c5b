"""onnxruntime against OpenVINO's CPU plugin on the graph ``ramvo export`` writes, batch 1.

OpenVINO is not a dependency: ``pip install openvino`` first. It runs with
float32 inference precision (on CPUs with AMX or AVX-512 BF16 its default
would be bfloat16, which is not exact), the latency hint, one stream, the
same threads and the input shape fixed to batch 1. Both engines' outputs are
compared with PyTorch's; calls interleaved, median of 60 per engine, 3 rounds.

    python benchmarks/ab_openvino.py            # ppo-256, 2 threads
    python benchmarks/ab_openvino.py ppo-1024 2
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
import onnxruntime as ort
import torch

from ramvo.configs import get_config
from ramvo.export import onnx_bytes
from ramvo.model.factory import build_model
from ramvo.model.inference import Inference


def main(config: str = "ppo-256", threads: int = 2) -> None:
    try:
        import openvino as ov
    except ImportError:
        sys.exit("ab_openvino.py: openvino is not installed; pip install openvino")
    torch.manual_seed(0)
    cfg = get_config(config)
    model = build_model(cfg).eval()
    graph = onnx_bytes(model)
    x = np.random.default_rng(0).standard_normal((1, 2, cfg.height, cfg.width), dtype=np.float32)
    with torch.no_grad():
        ref = Inference(model)(torch.from_numpy(x))[0].numpy()

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    options.log_severity_level = 3
    session = ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])
    core = ov.Core()
    ov_model = core.read_model(graph)
    ov_model.reshape({0: list(x.shape)})
    compiled = core.compile_model(ov_model, "CPU", {"INFERENCE_PRECISION_HINT": "f32",
                                                     "INFERENCE_NUM_THREADS": threads,
                                                     "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": 1})
    request = compiled.create_infer_request()
    engines = {"onnxruntime": lambda: session.run(None, {"pair": x})[0],
               f"openvino {ov.__version__.split('-')[0]}": lambda: list(request.infer({0: x}).values())[0]}
    print(f"# {config}, batch 1, {threads} thread(s)")
    for name, run in engines.items():
        print(f"{name}: max |pose - torch| = {np.abs(run() - ref).max():.1e}")
        for _ in range(20):
            run()
    times: dict[str, list[float]] = {name: [] for name in engines}
    for round_ in range(3):
        for name, run in (list(engines.items()) if round_ % 2 == 0 else list(engines.items())[::-1]):
            for _ in range(60):
                t = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t)
    for name, ts in times.items():
        print(f"{name:20s} median {1000 * statistics.median(ts):6.2f} ms  min {1000 * min(ts):6.2f} ms")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "ppo-256", int(sys.argv[2]) if len(sys.argv) > 2 else 2)
