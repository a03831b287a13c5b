"""Synthetic street datasets in the KITTI odometry layout, so everything runs with no download.

:mod:`ramvo.synth.world` builds the street along a trajectory, :mod:`ramvo.synth.render`
rasterises it through a pinhole camera with the textures of :mod:`ramvo.synth.textures`,
and :mod:`ramvo.synth.dataset` writes sequences (:func:`synthesize`).
"""

from .dataset import (
    FRAME_DT,
    KITTI_CAMERA,
    Camera,
    Renderer,
    SequencePlan,
    World,
    calib_text,
    car_trajectory,
    image_statistics,
    plan_sequence,
    render,
    sequence_renderer,
    synthesize,
)

__all__ = [
    "synthesize", "SequencePlan", "plan_sequence", "sequence_renderer", "render", "Renderer", "Camera",
    "KITTI_CAMERA", "World", "car_trajectory", "calib_text", "image_statistics", "FRAME_DT",
]
