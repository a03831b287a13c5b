"""Worker processes: how ramvo starts them and what each one sets up."""

from __future__ import annotations

import multiprocessing
from multiprocessing.context import BaseContext

import cv2


def init_worker() -> None:
    """Initialiser of a pool worker: OpenCV on one thread (the pool supplies the parallelism)."""
    cv2.setNumThreads(1)


def fresh_context() -> BaseContext:
    """A start method whose workers inherit no thread pools of the parent (OpenCV's, torch's):
    forkserver where the platform has it, else spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


__all__ = ["init_worker", "fresh_context"]
