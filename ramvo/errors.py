"""The exception hierarchy of ramvo.

Every error that a user can cause (bad file, bad argument, bad checkpoint) is a
subclass of :class:`RamvoError`. Library code raises them; only the CLI turns
them into one line on stderr and exit status 1.
"""

from __future__ import annotations


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none): what a
    one-line error quotes of an exception raised by a library ramvo calls."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


class RamvoError(Exception):
    """Base class of all errors raised on purpose by ramvo."""


class GeometryError(RamvoError):
    """Invalid pose or rotation data."""


class TrajectoryError(RamvoError):
    """A trajectory file that cannot be read or written."""


class MetricsError(RamvoError):
    """Trajectories that cannot be compared (length mismatch, too short...)."""


class DataError(RamvoError):
    """A dataset folder, image or sequence that cannot be used."""


class CalibrationError(DataError):
    """A camera calibration that cannot be read or does not fit the frames."""


class CacheError(DataError):
    """A preprocessing cache that cannot be built or read."""


class SynthError(RamvoError):
    """Invalid arguments for the synthetic world generator."""


class ConfigError(RamvoError):
    """Unknown config name, unknown override key or a badly typed value."""


class ModelError(RamvoError):
    """Model construction or input shape problems."""


class CheckpointError(RamvoError):
    """A checkpoint that is unreadable, unsafe, from a newer format or mismatched."""


class TrainError(RamvoError):
    """Training cannot start or must stop (non-finite loss, bad run folder...)."""


class PredictError(RamvoError):
    """Prediction input (image folder, video) that cannot be used."""


class ExportError(RamvoError):
    """Model export failures."""


class BenchError(RamvoError):
    """Benchmark configuration problems."""


class ExperimentError(RamvoError):
    """Experiment preset or results folder problems."""


class PlotError(RamvoError):
    """Figure generation problems."""
