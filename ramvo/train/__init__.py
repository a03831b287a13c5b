"""Training: the trainer (:func:`train`, :class:`TrainOptions`), the hybrid step, the losses,
REINFORCE and PPO, validation and multi-process training."""

from .trainer import TrainOptions, TrainResult, train

__all__ = ["train", "TrainOptions", "TrainResult"]
