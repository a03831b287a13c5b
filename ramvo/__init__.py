"""ramvo: RAM-VO, learned monocular visual odometry with hard attention.

The public API is re-exported here lazily, so ``import ramvo`` stays cheap and
torch is imported only when a model-related name is first used.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "RamvoError": "ramvo.errors",
    # trajectories and poses
    "read_kitti": "ramvo.trajectory",
    "write_kitti": "ramvo.trajectory",
    "read_tum": "ramvo.trajectory",
    "write_tum": "ramvo.trajectory",
    "load_trajectory": "ramvo.trajectory",
    # evaluation
    "evaluate": "ramvo.metrics",
    "kitti_odometry_error": "ramvo.metrics",
    "ate": "ramvo.metrics",
    "rpe": "ramvo.metrics",
    # data
    "synthesize": "ramvo.synth",
    "read_sequence": "ramvo.data.kitti",
    "build_cache": "ramvo.data.cache",
    "Camera": "ramvo.data.camera",
    "read_camera": "ramvo.data.camera",
    "read_calib": "ramvo.data.camera",  # deprecated name of read_camera
    # model and training
    "RamvoConfig": "ramvo.configs",
    "get_config": "ramvo.configs",
    "RamVO": "ramvo.model.ramvo",
    "Odometry": "ramvo.predict",
    "EpipolarOdometry": "ramvo.epipolar",
    "PredictOptions": "ramvo.pipeline",
    "run_predict": "ramvo.pipeline",
    "load_model": "ramvo.loading",
    "Calibration": "ramvo.calibration",
    "fit_calibration": "ramvo.calibration",
    "calibrate_checkpoint": "ramvo.calibration",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ramvo' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(__all__)
