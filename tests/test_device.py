"""The CPU ramvo runs on (``/proc/cpuinfo``), and the training arithmetic ``precision=auto`` picks."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ramvo import device
from ramvo.configs import get_config
from ramvo.device import CpuInfo, cpu_info, parse_cpuinfo, training_precision
from ramvo.model.factory import build_model
from ramvo.train.step import HybridStep

XEON = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz
flags\t\t: fpu sse sse2 avx avx2 avx512f avx512bw avx512_bf16 amx_bf16 amx_tile amx_int8

processor\t: 1
model name\t: another
flags\t\t: fpu
"""
EPYC = """processor\t: 0
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx avx2 fma
"""
ARM = """processor\t: 0
BogoMIPS\t: 50.00
Features\t: fp asimd
"""


def test_cpuinfo_names_the_model_and_its_vector_extensions():
    xeon = parse_cpuinfo(XEON)
    assert xeon is not None and xeon.model.startswith("Intel(R) Xeon(R) Platinum 8481C")
    assert xeon.extensions == ("AVX2", "AVX-512", "AVX512-BF16", "AMX") and xeon.native_bf16
    assert xeon.describe().endswith("(AVX2, AVX-512, AVX512-BF16, AMX)")
    epyc = parse_cpuinfo(EPYC)
    assert epyc == CpuInfo("AMD EPYC 7B13", frozenset({"fpu", "sse", "sse2", "avx", "avx2", "fma"}))
    assert epyc.extensions == ("AVX2",) and not epyc.native_bf16
    assert epyc.describe() == "AMD EPYC 7B13 (AVX2)"
    assert parse_cpuinfo(ARM) is None  # no x86 flags line
    assert CpuInfo("Apple M2").describe() == "Apple M2"
    assert CpuInfo("AVX-512 without AMX", frozenset({"avx512f", "avx512_bf16"})).native_bf16


def test_cpu_info_falls_back_to_the_platform(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.setattr(device, "CPUINFO", tmp_path / "absent")
    monkeypatch.setattr(device.platform, "processor", lambda: "arm")
    cpu_info.cache_clear()
    try:
        assert cpu_info() == CpuInfo("arm")
    finally:
        cpu_info.cache_clear()


def _cpu_with(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    info = parse_cpuinfo(text)
    monkeypatch.setattr(device, "cpu_info", lambda: info)


@pytest.mark.parametrize("text, auto", [(XEON, "bf16"), (EPYC, "fp32")])
def test_auto_precision_is_bf16_only_where_the_cpu_has_it(monkeypatch: pytest.MonkeyPatch, text: str, auto: str):
    _cpu_with(monkeypatch, text)
    assert training_precision("auto", "cpu") == auto
    assert training_precision("auto", torch.device("cuda")) == "fp32"
    assert training_precision("fp32", "cpu") == "fp32"
    assert training_precision("bf16", "cpu") == "bf16"  # asked for: kept, even where it is slower


@pytest.mark.parametrize("text, dtype", [(XEON, torch.bfloat16), (EPYC, torch.float32)])
def test_training_step_autocasts_as_auto_resolves(monkeypatch: pytest.MonkeyPatch, text: str, dtype: torch.dtype):
    _cpu_with(monkeypatch, text)
    cfg = get_config("ppo-256", ["hidden=16", "glimpses=2", "height=64", "width=160", "precision=auto"])
    step = HybridStep(build_model(cfg).train(), cfg)
    with step._autocast(torch.zeros(1, 2, 64, 160)):
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == dtype
