"""Synthetic pretraining as code: streets rendered along real drives, then a training on them.

A *pretraining* (:data:`PRETRAININGS`) names the real ground-truth drives whose motion it
renders (training and validation), a config with its overrides, and its epochs.
:func:`render_streets` renders each drive once into a folder in the KITTI layout that every
pretraining shares (a drive already written whole is skipped, so an interrupted rendering
resumes with the drive it was on); :func:`run_pretraining` renders what is missing and trains,
resuming an interrupted run, into the run folder ``OUT``. No pretraining renders a drive of the shared
subset (00, 02, 05, 07): a leave-one-out fold never pretrains on the motion of its held-out
drive, and 07 (a test drive of the paper) is never used.

    ramvo experiment --preset pretrain --recipe synth-gt --data KITTI_POSES --out runs/pretrain-synth
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..configs import RamvoConfig, get_config
from ..data.splits import SHARED_SUBSET
from ..errors import ExperimentError
from ..synth import synthesize
from ..train.trainer import TrainOptions, TrainResult, train

__all__ = ["Pretraining", "PRETRAININGS", "pretraining_config", "poses_folder", "render_streets", "run_pretraining"]


@dataclass(frozen=True)
class Pretraining:
    """Which real drives' motion is rendered, and how the model is trained on the streets."""

    name: str
    train: tuple[str, ...]
    val: tuple[str, ...]
    epochs: int
    config: str = "anchored-256"
    overrides: tuple[str, ...] = ("step_loss=1",)
    description: str = ""

    @property
    def drives(self) -> tuple[str, ...]:
        return (*self.train, *self.val)

    @property
    def split(self) -> str:
        return f"train={','.join(self.train)}:val={','.join(self.val)}"


PRETRAININGS: dict[str, Pretraining] = {p.name: p for p in (
    Pretraining("synth-gt", ("04", "06", "09"), ("10",), 14,
                description="the bundled weights' pretraining: 2,960 pairs of 04, 06, 09, validated on 10; "
                "14 epochs, 2,590 updates"),
    Pretraining("synth-gt-wide", ("04", "06", "08", "09"), ("10",), 6, overrides=("step_loss=1", "rl_start_epoch=2"),
                description="08 as well: 7,030 pairs, 2.4x the motion and 2.5x the gentle curves (0.1-0.5 deg a frame: 1,934 against 778); 6 epochs, "
                "2,640 updates (2 % more than synth-gt), the policy trained from update 880 (synth-gt: 740). In 154 "
                "frames of 08 (3.8 %, most in 13-62, where its ground truth drops 2 m) the camera is over 0.3 m "
                "off its height above the synthetic road: unrealistic views, exact motion"),
    Pretraining("synth-gt-road", ("04", "06", "08", "09"), ("10",), 6,
                overrides=("step_loss=1", "rl_start_epoch=2", "road_glimpse=true"),
                description="synth-gt-wide with the last of the 8 glimpses on the road just ahead (road_glimpse): "
                "the same streets, updates and glimpses, 7 placed by the policy"),
)}


def _pretraining(name: str) -> Pretraining:
    if name not in PRETRAININGS:
        raise ExperimentError(f"unknown pretraining {name!r}; choose one of {', '.join(PRETRAININGS)}")
    return PRETRAININGS[name]


def pretraining_config(name: str, overrides: Sequence[str] = (), config: str | None = None) -> RamvoConfig:
    """The config a pretraining trains (its epochs are :attr:`Pretraining.epochs`); ``config``
    trains another preset with the pretraining's overrides (the paper tables' rows pretrain so)."""
    p = _pretraining(name)
    return get_config(config or p.config, [*p.overrides, *overrides])


def poses_folder(data: Path) -> Path:
    """The folder of the ground-truth pose files: ``DATA/poses`` of a KITTI root, else ``DATA``."""
    data = Path(data)
    return data / "poses" if (data / "poses").is_dir() else data


def _frames(path: Path) -> int:
    with open(path) as fh:
        return sum(1 for line in fh if line.strip())


def render_streets(poses: Path, out: Path, drives: Sequence[str], workers: int = 2,
                   progress: bool = False, flag: str = "--data") -> Path:
    """Render a street along each drive's ground-truth poses into ``out`` (KITTI layout, the
    world seeded by the drive's name, as ``ramvo synth --sequences XX --poses XX.txt``); a drive
    already written whole is skipped. Returns ``out``. ``flag``: the option that gave ``poses``
    (named when they are missing)."""
    poses = poses_folder(poses)
    missing = [d for d in drives if not (poses / f"{d}.txt").is_file()]
    if missing:
        raise ExperimentError(f"no ground-truth poses {', '.join(f'{d}.txt' for d in missing)} in {poses}: give "
                              f"{flag} the folder of {', '.join(f'{d}.txt' for d in drives)} (KITTI's poses/, "
                              "e.g. ../shared/data/kitti-poses) or a KITTI root holding it")
    out = Path(out)
    for drive in drives:
        frames = _frames(poses / f"{drive}.txt")
        images = out / "sequences" / drive / "image_0"
        have = sum(1 for _ in images.glob("*.png")) if images.is_dir() else 0
        if (out / "poses" / f"{drive}.txt").is_file() and have == frames:
            continue
        synthesize(out, [drive], frames, seed=0, poses_file=poses / f"{drive}.txt", workers=workers,
                   progress=progress)
    return out


def run_pretraining(name: str, poses: Path, out: Path, streets: Path | None = None,
                    overrides: Sequence[str] = (), config: str | None = None, cache_dir: Path | None = None,
                    progress: bool = False, max_batches_per_epoch: int | None = None,
                    epochs: int | None = None, poses_flag: str = "--data") -> TrainResult:
    """Render the pretraining's streets (into ``streets``, default ``OUT/streets``) and train it
    (``config``: another preset, see :func:`pretraining_config`) into the run folder ``OUT``,
    resuming an interrupted run; a finished one trains no further."""
    p = _pretraining(name)
    shared = sorted(set(p.drives) & set(SHARED_SUBSET))
    if shared:  # a guard for new entries of PRETRAININGS
        raise ExperimentError(f"pretraining {name!r} renders {', '.join(shared)}, drives of the shared subset")
    root = render_streets(poses, Path(streets) if streets else Path(out) / "streets", p.drives, progress=progress,
                          flag=poses_flag)
    run = Path(out)
    return train(pretraining_config(name, overrides, config),
                 TrainOptions(data=root, split=p.split, out=run, epochs=epochs or p.epochs,
                              resume=(run / "checkpoints" / "last.pt").exists(), cache_dir=cache_dir,
                              progress=progress, max_batches_per_epoch=max_batches_per_epoch))
