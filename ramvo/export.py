"""ONNX export, the onnxruntime engine and the fastest exact inference path.

The exported graph is the whole recurrent model as it predicts
(:meth:`ramvo.model.ramvo.RamVO.infer`): the glimpse loop unrolled (T glimpses
for each of the ``predict_rollouts`` rollouts), the policy's draws fixed by
``predict_seed`` and stored in the graph as constants, the rollouts' poses
averaged. Input ``pair [B, 2, H, W]`` float32 (z-scored
frames t and t+1, any batch size B); outputs ``pose [B, 6]`` and
``locations [B, K T, 2]``, and for a model with ESP-VO's uncertainty head a third,
``log_var [B, 6]`` (the log-variance of the normalised pose)::

    from ramvo.export import export_onnx, OnnxModel, OnnxOdometry, fast_model

    export_onnx(model, "ramvo.onnx")                    # a file, written atomically
    engine = OnnxModel.from_model(model)                # the same graph in memory
    out = engine(pair)                                  # out.pose, out.locations (tensors)
    vo = OnnxOdometry.from_checkpoint("best.pt")        # Odometry on onnxruntime
    fast = fast_model(model)                            # the fastest exact engine here

Why onnxruntime: at batch 1 the model is a chain of ~800 small operations
(14 convolutions on 32 x 32 patches per glimpse, matrix-vector products, the
LSTM gates). onnxruntime runs those convolutions in a blocked (NCHWc) layout
with fused ReLUs and a low per-operation cost, 2 to 2.5 times faster than
PyTorch's eager mode on the same threads, with outputs equal to it within
1e-6 (see ``benchmarks/README.md`` for the measurements).
"""

from __future__ import annotations

import io
import logging
import os
from pathlib import Path
from typing import Any

import torch
import torch.nn as nn

from .configs import RamvoConfig
from .data.camera import Camera
from .data.preprocess import ImageStats, PreprocessSettings
from .data.targets import TargetStats
from .errors import ExportError, first_line
from .fileio import atomic_path, check_output_path
from .model.inference import Inference, InferenceOutput, fused, has_uncertainty_head
from .predict import Odometry

log = logging.getLogger(__name__)

__all__ = [
    "InferenceOutput",
    "Inference",
    "onnx_bytes",
    "export_onnx",
    "OnnxModel",
    "TorchInference",
    "fast_model",
    "fused",
    "max_abs_diff",
    "OnnxOdometry",
    "OPSET",
    "ENGINES",
]

OPSET = 17
"""ONNX opset of the exported graph (LayerNormalization is a single node from 17 on)."""
ENGINES = ("torch", "onnx")
"""Inference engines: PyTorch eager mode, and onnxruntime on the exported graph."""
_PROTOBUF_LIMIT = 2 * 1024**3
"""ONNX files hold their weights in one protobuf message, at most 2 GiB."""


def _config_of(model: nn.Module) -> "RamvoConfig":
    cfg = getattr(model, "cfg", None)
    if cfg is None:
        raise ExportError(f"cannot export a {type(model).__name__}: it has no .cfg; "
                          "export a RamVO (or DeepVO) built from a RamvoConfig")
    return cfg


def _check_size(model: nn.Module) -> None:
    nbytes = sum(p.numel() * p.element_size() for p in model.parameters())
    if nbytes >= _PROTOBUF_LIMIT * 0.98:
        raise ExportError(
            f"{type(model).__name__} holds {nbytes / 1024**3:.2f} GiB of weights, over the 2 GiB "
            "an ONNX file can hold in one piece; export a smaller config (e.g. fewer hidden units "
            "or a smaller image)"
        )


def _export(model: nn.Module, f: Any, batch: int = 1) -> None:
    """Trace ``model.infer`` and write ONNX to ``f``.

    The glimpse encoders are exported unfused: onnxruntime runs the grouped
    convolutions of :func:`fused` about 6 % slower than the separate ones
    (PyTorch eager runs them about 6 % faster, so :class:`TorchInference` fuses).
    """
    import warnings

    cfg = _config_of(model)
    _check_size(model)
    was_training = model.training
    model.eval()
    example = torch.zeros(batch, 2, cfg.height, cfg.width,
                          device=next(model.parameters()).device)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            # the tracer warns about Python ints taken from shapes; the batch axis is
            # declared dynamic below and every other shape is fixed by the config
            warnings.simplefilter("ignore")
            function = Inference(model)
            torch.onnx.export(
                function,
                (example,),
                f,
                input_names=["pair"],
                output_names=function.outputs,
                dynamic_axes={name: {0: "batch"} for name in ["pair", *function.outputs]},
                opset_version=OPSET,
                do_constant_folding=True,
                dynamo=False,
            )
    except ExportError:
        raise
    except Exception as exc:  # noqa: BLE001 - the exporter raises many types
        first = first_line(exc)
        raise ExportError(f"ONNX export of config {cfg.name!r} failed: {first}") from None
    finally:
        model.train(was_training)


def onnx_bytes(model: nn.Module) -> bytes:
    """The exported ONNX graph of ``model`` (its ``infer``, dynamic batch) as bytes."""
    buf = io.BytesIO()
    _export(model, buf)
    return buf.getvalue()


def export_onnx(model: nn.Module, path: str | os.PathLike[str], check: bool = True) -> Path:
    """Write ``model`` as ONNX to ``path`` atomically; return the path.

    The output folder is checked before the (slow) export. With ``check``, the
    file is loaded back with onnxruntime (when installed) and its outputs
    compared with PyTorch's on one random pair; a difference above 1e-4 is an
    :class:`ExportError` and no file is written.
    """
    target = check_output_path(path, "ONNX file")
    data = onnx_bytes(model)
    if check:
        try:
            engine = OnnxModel(data, _config_of(model))
        except ImportError:
            log.info("onnxruntime is not installed: %s is not checked", target)
        else:
            diff = max_abs_diff(engine, model)
            if diff > 1e-4:
                raise ExportError(f"the exported graph differs from PyTorch by {diff:.2e} "
                                  f"(more than 1e-4); {target} was not written")
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return target


def _ort() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise ImportError("onnxruntime is not installed; pip install onnxruntime, "
                          "or use the torch engine") from None
    return onnxruntime


class OnnxModel(nn.Module):
    """An exported RAM-VO (or DeepVO) run by onnxruntime (CPU), called like the model's ``infer``.

    ``engine(pair)`` with ``pair [B, 2, H, W]`` (a tensor or a float32 array)
    returns :class:`InferenceOutput` tensors; a graph exported from a model with
    ESP-VO's uncertainty head also answers ``engine.forward_uncertain(pair)``,
    like the model. It has no parameters, so
    ``.to("cpu")`` and ``.eval()`` are no-ops and it can stand in for the model
    inside :class:`ramvo.predict.Odometry`.

    Args:
        source: ONNX bytes or the path of an ``.onnx`` file.
        config: the config it was exported from (input size, glimpses).
        threads: onnxruntime intra-op threads; default ``torch.get_num_threads()``.
    """

    def __init__(self, source: bytes | str | os.PathLike[str], config: "RamvoConfig",
                 threads: int | None = None) -> None:
        super().__init__()
        ort = _ort()
        self.cfg = config
        self.threads = int(threads or torch.get_num_threads())
        options = ort.SessionOptions()
        options.intra_op_num_threads = self.threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3  # errors only
        model = source if isinstance(source, bytes) else str(source)
        try:
            self.session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own types
            where = "" if isinstance(source, bytes) else f" {source}"
            first = first_line(exc)
            raise ExportError(f"onnxruntime cannot load the ONNX model{where}: {first}") from None
        outputs = [o.name for o in self.session.get_outputs()]
        self.uncertain = "log_var" in outputs
        """Whether the graph has ESP-VO's log-variance output (as :attr:`ramvo.model.base.VOModel.uncertain`)."""

    @classmethod
    def from_model(cls, model: nn.Module, threads: int | None = None) -> "OnnxModel":
        """Export ``model`` in memory and load it into onnxruntime."""
        _ort()  # fail before the export when onnxruntime is missing
        return cls(onnx_bytes(model), _config_of(model), threads)

    def forward(self, pair: Any) -> InferenceOutput:
        """``pair [B, 2, H, W]`` -> :class:`InferenceOutput` (the exported ``infer``)."""
        pose, locations = self._run(pair)[:2]
        return InferenceOutput(torch.from_numpy(pose), torch.from_numpy(locations))

    def infer(self, pair: Any) -> InferenceOutput:
        """The same as calling the engine: what :class:`ramvo.predict.Odometry` calls."""
        return self(pair)

    def forward_uncertain(self, pair: Any) -> tuple[InferenceOutput, torch.Tensor]:
        """Like :meth:`forward`, plus ESP-VO's log-variance ``[B, 6]`` of the normalised pose."""
        if not self.uncertain:
            raise ExportError("this ONNX model has no log_var output; export a model with "
                              "the uncertainty head (espvo-small)")
        pose, locations, log_var = self._run(pair)
        return (InferenceOutput(torch.from_numpy(pose), torch.from_numpy(locations)),
                torch.from_numpy(log_var))

    def _run(self, pair: Any) -> list[Any]:
        import numpy as np

        cfg = self.cfg
        if isinstance(pair, torch.Tensor):
            pair = pair.detach().to("cpu", torch.float32).numpy()
        x = np.ascontiguousarray(pair, dtype=np.float32)
        if x.ndim != 4 or x.shape[1:] != (2, cfg.height, cfg.width):
            raise ExportError(f"the ONNX model expects image pairs [B, 2, {cfg.height}, "
                              f"{cfg.width}], got {list(x.shape)}")
        return self.session.run(None, {"pair": x})


class TorchInference(nn.Module):
    """The PyTorch model's ``infer`` under ``torch.inference_mode``, glimpse encoders fused.

    The engine used where onnxruntime is missing; returns :class:`InferenceOutput`.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.cfg = _config_of(model)
        self.model = fused(model).eval()

    def forward(self, pair: torch.Tensor) -> InferenceOutput:
        with torch.inference_mode():
            out = self.model.infer(pair)
        return InferenceOutput(out.pose, out.locations)

    def infer(self, pair: torch.Tensor) -> InferenceOutput:
        return self(pair)


def fast_model(model: nn.Module, engine: str = "auto", threads: int | None = None) -> nn.Module:
    """The fastest exact inference engine for ``model`` (its ``infer``).

    ``engine``: "onnx" (onnxruntime on the exported graph), "torch" (eager
    PyTorch under inference mode) or "auto": onnx when onnxruntime is installed
    and the model can be exported, else torch. Both return
    :class:`InferenceOutput` and agree with the eager model to 1e-5.
    """
    if engine not in ("auto", *ENGINES):
        raise ExportError(f"unknown engine {engine!r}; choose auto, {', '.join(ENGINES)}")
    if engine == "torch":
        return TorchInference(model)
    if engine == "auto":
        try:
            _ort()
            return OnnxModel.from_model(model, threads)
        except (ImportError, ExportError) as exc:
            log.info("onnx engine unavailable (%s); using PyTorch", exc)
            return TorchInference(model)
    try:
        return OnnxModel.from_model(model, threads)
    except ImportError as exc:
        raise ExportError(str(exc)) from None


def max_abs_diff(engine: nn.Module, model: nn.Module, pair: torch.Tensor | None = None,
                 batch: int = 2, seed: int = 0) -> float:
    """Largest absolute difference of ``pose`` and ``locations`` (and of ``log_var`` where
    both have an uncertainty head) between an engine and the eager ``model.infer``, on
    ``pair`` or on ``batch`` random pairs."""
    cfg = _config_of(model)
    if pair is None:
        g = torch.Generator().manual_seed(seed)
        pair = torch.randn(batch, 2, cfg.height, cfg.width, generator=g)
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode():
            ref = model.infer(pair)
            out = engine.infer(pair)
            pairs = [(out.pose, ref.pose), (out.locations, ref.locations)]
            if has_uncertainty_head(model) and has_uncertainty_head(engine):
                pairs.append((engine.forward_uncertain(pair)[1], model.forward_uncertain(pair)[1]))
    finally:
        model.train(was_training)
    diffs = [float((a.double() - b.double()).abs().max()) if a.numel() else 0.0 for a, b in pairs]
    return max(diffs)


def _cpu_only(device: str | torch.device) -> None:
    if torch.device(device).type != "cpu":
        raise ExportError(f"the onnx engine runs on the CPU only, not on {device}; "
                          "use --engine torch for a GPU")


class OnnxOdometry(Odometry):
    """:class:`ramvo.predict.Odometry` on onnxruntime: same preprocessing, same API.

    ``OnnxOdometry.from_checkpoint(path)`` loads the checkpoint, exports its
    model in memory and runs it with onnxruntime (CPU only). A model that is
    already an :class:`OnnxModel` is used as it is.
    """

    def __init__(
        self,
        model: nn.Module,
        config: "RamvoConfig",
        image_stats: "ImageStats",
        target_stats: "TargetStats",
        settings: "PreprocessSettings | None" = None,
        device: str | torch.device = "cpu",
        threads: int | None = None,
        **cameras: Any,
    ) -> None:
        """``cameras``: :class:`~ramvo.predict.Odometry`'s ``model_camera``, ``model_fps`` and ``camera``."""
        _cpu_only(device)
        if not isinstance(model, OnnxModel):
            try:
                model = OnnxModel.from_model(model.to("cpu"), threads)
            except ImportError as exc:
                raise ExportError(str(exc)) from None
        super().__init__(model, config, image_stats, target_stats, settings, "cpu", **cameras)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str], device: str = "cpu", rollouts: int | None = None,
                        seed: int | None = None, camera: Camera | None = None) -> "OnnxOdometry":
        """:meth:`ramvo.predict.Odometry.from_checkpoint` on onnxruntime (``device`` must be cpu)."""
        _cpu_only(device)  # before the (slow) load, and before asking for a GPU
        return super().from_checkpoint(path, device, rollouts, seed, camera)  # type: ignore[return-value]
