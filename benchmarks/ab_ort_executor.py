"""onnxruntime's sequential executor against its parallel one, ppo-256 at batch 1.

Each variant runs in its own process (spinning thread pools of several sessions
in one process distort each other); median of 60 calls after 10 warm-up calls.

    python benchmarks/ab_ort_executor.py            # all three variants, twice
    python benchmarks/ab_ort_executor.py seq 2 1    # one: mode, intra-op, inter-op threads
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

VARIANTS = (("seq", 2, 1), ("par", 1, 2), ("par", 2, 2))


def measure(mode: str, intra: int, inter: int, config: str = "ppo-256") -> float:
    import numpy as np
    import onnxruntime as ort
    import torch

    from ramvo.configs import get_config
    from ramvo.export import onnx_bytes
    from ramvo.model.factory import build_model

    torch.manual_seed(0)
    so = ort.SessionOptions()
    so.intra_op_num_threads, so.inter_op_num_threads = intra, inter
    so.execution_mode = ort.ExecutionMode.ORT_PARALLEL if mode == "par" else ort.ExecutionMode.ORT_SEQUENTIAL
    session = ort.InferenceSession(onnx_bytes(build_model(get_config(config)).eval()), so,
                                   providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).standard_normal((1, 2, 360, 1200), dtype=np.float32)
    for _ in range(10):
        session.run(None, {"pair": x})
    times = []
    for _ in range(60):
        t = time.perf_counter()
        session.run(None, {"pair": x})
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


if __name__ == "__main__":
    if len(sys.argv) == 4:
        mode, intra, inter = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
        print(f"{mode} intra {intra} inter {inter}: median {measure(mode, intra, inter):.2f} ms")
    else:
        for _ in range(2):
            for mode, intra, inter in VARIANTS:
                subprocess.run([sys.executable, __file__, mode, str(intra), str(inter)], check=True)
