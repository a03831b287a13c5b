"""Where a command runs: the torch device (one check shared by training, prediction and the
plots), the CPU and its vector extensions, and the training arithmetic they call for."""

from __future__ import annotations

import functools
import platform
from dataclasses import dataclass
from pathlib import Path

import torch

from .errors import RamvoError

__all__ = ["CpuInfo", "cpu_info", "parse_cpuinfo", "resolve_device", "training_precision"]

CPUINFO = Path("/proc/cpuinfo")

EXTENSIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("AVX2", ("avx2",)),
    ("AVX-512", ("avx512f",)),
    ("AVX512-BF16", ("avx512_bf16",)),
    ("AMX", ("amx_bf16", "amx_tile")),
)
"""The vector extensions that decide how fast the models run: (name, any of these
``/proc/cpuinfo`` flags)."""

NATIVE_BF16 = frozenset({"avx512_bf16", "amx_bf16"})
"""Flags of CPUs that compute in bfloat16 natively; elsewhere bfloat16 is emulated and slower
than float32 (ppo-256's training: 1.7x faster with AMX, 1.6x slower on an AVX2-only EPYC)."""


def resolve_device(name: str | torch.device, error: type[RamvoError] = RamvoError) -> torch.device:
    """``"auto"`` (CUDA when there is a GPU, else the CPU), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
    as a :class:`torch.device`; ``error`` (one line) for an unknown name or a missing GPU."""
    if str(name) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise error(f"unknown device {name!r}; use auto, cpu or cuda") from None
    if device.type not in ("cpu", "cuda"):
        raise error(f"unknown device {name!r}; use auto, cpu or cuda")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise error("--device cuda asked but no CUDA GPU is available; use --device cpu or auto")
    return device


@dataclass(frozen=True)
class CpuInfo:
    """The CPU model and its feature flags (as ``/proc/cpuinfo`` names them)."""

    model: str
    flags: frozenset[str] = frozenset()

    @property
    def extensions(self) -> tuple[str, ...]:
        """The extensions of :data:`EXTENSIONS` this CPU has, e.g. ``("AVX2",)``."""
        return tuple(name for name, flags in EXTENSIONS if self.flags & set(flags))

    @property
    def native_bf16(self) -> bool:
        """Whether it computes in bfloat16 natively (AMX or AVX512-BF16)."""
        return bool(self.flags & NATIVE_BF16)

    def describe(self) -> str:
        """``AMD EPYC 7B13 (AVX2)``: the model and its extensions (the model alone without any)."""
        return f"{self.model} ({', '.join(self.extensions)})" if self.extensions else self.model


def parse_cpuinfo(text: str) -> CpuInfo | None:
    """The model and flags of the first processor of a ``/proc/cpuinfo`` text (None without
    a flags line: not an x86 Linux)."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    if "flags" not in fields:
        return None
    model = fields.get("model name") or platform.processor() or platform.machine() or "unknown CPU"
    return CpuInfo(model, frozenset(fields["flags"].split()))


@functools.lru_cache(maxsize=1)
def cpu_info() -> CpuInfo:
    """This machine's CPU: from ``/proc/cpuinfo`` on Linux, else ``platform.processor()``
    (without flags)."""
    try:
        info = parse_cpuinfo(CPUINFO.read_text(encoding="utf-8", errors="replace"))
    except OSError:
        info = None
    return info or CpuInfo(platform.processor() or platform.machine() or "unknown CPU")


def training_precision(precision: str, device: torch.device | str) -> str:
    """The arithmetic a training step on ``device`` runs for the config field ``precision``:
    ``"auto"`` is ``"bf16"`` on a CPU with native bfloat16 (:attr:`CpuInfo.native_bf16`) and
    ``"fp32"`` elsewhere, CUDA included; ``"fp32"`` and ``"bf16"`` are kept as they are."""
    if precision != "auto":
        return precision
    if torch.device(device).type == "cpu" and cpu_info().native_bf16:
        return "bf16"
    return "fp32"
