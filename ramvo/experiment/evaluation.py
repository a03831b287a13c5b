"""Trajectories predicted into a folder and their metrics, cached beside them while what
produced them (a checkpoint, a baseline's parameters) is unchanged."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..fileio import read_json, write_json
from ..metrics import evaluate
from ..tables import finite
from ..trajectory import write_kitti

#: Metrics of a sequence set, in table order: (key, header, unit).
METRICS: tuple[tuple[str, str, str], ...] = (
    ("t_rel", "t_rel", "%"),
    ("r_rel", "r_rel", "deg/100 m"),
    ("ate", "ATE", "m"),
    ("rpe_trans", "RPE", "m"),
    ("rpe_rot", "RPE", "deg"),
)
METRIC_KEYS = tuple(k for k, _, _ in METRICS)
#: Calibration of a predicted uncertainty (ESP-VO): percent of the frame-to-frame pose
#: components whose error is within 1 and 2 predicted standard deviations (None for other models).
UNCERTAINTY_KEYS = ("sigma1", "sigma2")
ALL_KEYS = (*METRIC_KEYS, *UNCERTAINTY_KEYS)

def stamp(path: Path) -> list[int] | None:
    """(size, mtime in ns) of a file, None if it is missing: changes whenever the file is rewritten."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return [int(st.st_size), int(st.st_mtime_ns)]


def sequence_metrics(gt: np.ndarray, pred: np.ndarray) -> dict[str, Any]:
    """The metrics of one predicted sequence (after SE(3) alignment for the ATE), JSON-ready."""
    d = evaluate(gt, pred, align="se3").to_dict()
    out = {k: finite(d[k]) for k in (*METRIC_KEYS, "n_poses", "gt_length_m", "n_segments")}
    if d.get("note"):
        out["note"] = d["note"]
    return out
class Evaluator:
    """Predicts sequences into ``folder/pred`` and caches their metrics in ``folder/evaluation.json``.

    The cache of a sequence is valid while ``key`` (what produced the prediction:
    a checkpoint stamp, a baseline's parameters) is unchanged and its trajectory
    file still exists.
    """

    def __init__(self, folder: Path, key: dict[str, Any], ground_truth: Mapping[str, np.ndarray]) -> None:
        self.folder = folder
        self.key = json.loads(json.dumps(key))  # as it reads back from the cache
        self.gt = ground_truth
        self.path = folder / "evaluation.json"
        (folder / "pred").mkdir(parents=True, exist_ok=True)
        cached = read_json(self.path) or {}
        self.data: dict[str, Any] = dict(cached) if cached.get("key") == self.key else {"key": self.key}
        self.data.setdefault("sequences", {})

    def evaluate(self, names: Sequence[str],
                 predict: Callable[[str], np.ndarray | tuple[np.ndarray, dict[str, Any]]]
                 ) -> dict[str, dict[str, Any]]:
        """Metrics of each sequence; ``predict(name)`` returns its poses, or the poses and
        extra metrics of the sequence (a dict merged into its results)."""
        results: dict[str, dict[str, Any]] = {}
        for name in names:
            cached = self.data["sequences"].get(name)
            pred_file = self.folder / "pred" / f"{name}.txt"
            if cached is not None and pred_file.exists():
                results[name] = cached
                continue
            predicted = predict(name)
            poses, extra = predicted if isinstance(predicted, tuple) else (predicted, {})
            write_kitti(pred_file, poses)
            results[name] = {**sequence_metrics(self.gt[name], poses), **extra}
            self.data["sequences"][name] = results[name]
            self.save()
        return results

    def save(self, **extra: Any) -> None:
        self.data.update(extra)
        write_json(self.path, self.data)


__all__ = ["METRICS", "METRIC_KEYS", "UNCERTAINTY_KEYS", "ALL_KEYS", "Evaluator", "stamp", "sequence_metrics"]
