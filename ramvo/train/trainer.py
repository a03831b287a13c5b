"""The hybrid RAM-VO trainer (paper section IV).

Per supervised batch:

1. forward with a stochastic policy: pose, sampled locations, log-probs, baselines;
2. supervised loss ``L = MSE(translation) + k MSE(rotation)`` on normalised targets,
   reward ``R = 1 / (1 + L)`` per sample (detached);
3. one backward of ``L.mean()`` (glimpse network, core, regressor) plus, once the
   curriculum switches RL on, the REINFORCE and baseline losses (locator and
   baseliner; the detached states and locations keep the two graphs apart);
4. for PPO, the batch goes to the replay memory and the locator/critic are
   refined ``ppo_updates`` times on it (the paper's 20:1).

Run folder layout::

    RUN/config.json            the config, seen whole
    RUN/checkpoints/last.pt    written every epoch, every few minutes and on Ctrl-C
    RUN/checkpoints/best.pt    best validation metric so far
    RUN/history.jsonl          one JSON line per epoch (losses, reward, std, val metrics)
    RUN/tb/                    TensorBoard logs
    RUN/val/XX.txt             latest validation trajectories (KITTI format)

Rehearsal (``rehearse`` of the config, ``TrainOptions.rehearse``): a fraction of every epoch's
pairs comes from other drives (the synthetic streets a pretraining trained on) in place of the
training drives' own, so a fine-tuning keeps what its pretraining saw; the epoch keeps the
training drives' pair count, and the statistics are those of the mixture it draws.

Windows (``window`` of the config): an epoch's batches are made of windows of that many
consecutive pairs of one drive, shuffled window by window (non-overlapping, from an offset drawn
per drive and epoch), and a window's pairs share their flip and reversal, so ``window_loss`` can
weigh the error of their summed motion (:class:`ramvo.train.step.HybridStep`).

Moving average (``ema`` of the config): after every update an exponential moving average of the
weights is updated (:class:`torch.optim.swa_utils.AveragedModel`); validation and the checkpoints'
``model`` are the average, and the checkpoints keep the weights being trained as ``train_model``
(dropped by :func:`ramvo.checkpoint.strip_checkpoint`).

Resuming (``resume=True``) restores model, both optimizers, the PPO memory, the
RNG states and the position inside the epoch; the data order of an epoch is a
pure function of (seed, epoch), so a resumed run sees the same batches.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np
import torch
from torch import Tensor
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from torch.utils.data import Dataset

from ..checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from ..loading import load_weights
from ..configs import RamvoConfig
from ..data.cache import build_cache
from ..data.camera import training_camera
from ..data.dataset import PairDataset, stats_from_sequences
from ..data.kitti import list_sequences
from ..data.preprocess import ImageStats, PreprocessSettings
from ..data.splits import get_split
from ..data.targets import TargetStats, integrate_targets
from ..device import resolve_device
from ..errors import CheckpointError, ConfigError, TrainError, first_line
from ..fileio import atomic_open, check_output_dir
from ..geometry import rebase
from ..metrics import evaluate
from ..model.factory import build_model
from ..progress import progress_bar
from ..tables import finite
from ..trajectory import write_kitti
from . import distributed as D
from .blend import weights_in_units
from .step import HybridStep, _Forward
from .validate import predict_dataset

log = logging.getLogger(__name__)

RUN_LENGTH_FIELDS = ("epochs", "budget_cpu_s")
"""Config fields that only say how long a run goes on: ``--resume`` accepts new values of them
(a larger ``budget_cpu_s`` continues a run that its budget ended); every other field must match."""


@dataclass
class TrainOptions:
    """How to run a training (the what is the :class:`RamvoConfig`)."""

    data: Path
    split: str
    out: Path
    epochs: int | None = None  # overrides config.epochs
    resume: bool = False
    device: str = "auto"  # auto | cpu | cuda
    cache_dir: Path | None = None
    progress: bool = True
    deterministic: bool = False
    detect_anomaly: bool = False
    checkpoint_seconds: float = 120.0
    max_batches_per_epoch: int | None = None  # for smoke tests
    init_from: Path | None = None  # start from another checkpoint's weights (fine-tuning)
    rehearse: Path | None = None  # a KITTI-layout root whose drives rehearsal draws from (config rehearse)
    rehearse_drives: tuple[str, ...] | None = None  # which of them (None: every drive there with poses)
    on_epoch_end: Callable[[dict[str, Any]], None] | None = None


@dataclass
class TrainResult:
    run_dir: Path
    last_checkpoint: Path
    best_checkpoint: Path
    history: list[dict[str, Any]] = field(default_factory=list)


def cpu_seconds(history: list[dict[str, Any]]) -> float:
    """CPU seconds spent in the training epochs of a run's history."""
    return sum(float(r.get("cpu_seconds", 0.0)) for r in history)


def checkpoint_cpu_seconds(state: Mapping[str, Any]) -> float:
    """Training CPU seconds a checkpoint's run had spent: its finished epochs, plus the batches of
    the epoch it was saved in (a checkpoint saved by an interrupt)."""
    partial = float(state.get("epoch_cpu_seconds", 0.0)) if int(state.get("batch", 0)) > 0 else 0.0
    return cpu_seconds(list(state.get("history", []))) + partial


def budget_spent(cfg: RamvoConfig, history: list[dict[str, Any]], pending: float = 0.0) -> bool:
    """Whether a run with this history has used the config's ``budget_cpu_s`` (with ``pending``
    seconds of an epoch not yet in it); never without a budget."""
    return cfg.budget_cpu_s > 0 and cpu_seconds(history) + pending >= cfg.budget_cpu_s


def epoch_order(n: int, seed: int, epoch: int) -> Tensor:
    """The permutation of sample indices for ``epoch``: a pure function of (seed, epoch)."""
    g = torch.Generator().manual_seed(int(seed) * 100_003 + int(epoch))
    return torch.randperm(n, generator=g)


def rehearsal_order(own: int, rehearsal: int, fraction: float, seed: int, epoch: int) -> Tensor:
    """The sample indices of an epoch of ``own`` pairs of which ``round(fraction * own)`` are drawn
    from the ``rehearsal`` pairs (indices ``own`` .. ``own + rehearsal - 1``, each at most once
    unless there are fewer of them) and the rest from the own pairs (indices below ``own``, each at
    most once), shuffled together: a pure function of (seed, epoch)."""
    if own < 1 or rehearsal < 1 or not 0.0 <= fraction < 1.0:
        raise TrainError(f"a rehearsal epoch needs own and rehearsal pairs and a fraction in [0, 1) "
                         f"(got {own}, {rehearsal}, {fraction})")
    k = int(round(fraction * own))
    g = torch.Generator().manual_seed((int(seed) * 100_003 + int(epoch)) ^ 0x5EEDCAFE)
    mine = torch.randperm(own, generator=g)[: own - k]
    laps = max(1, -(-k // rehearsal))
    drawn = torch.cat([torch.randperm(rehearsal, generator=g) for _ in range(laps)])[:k] + own
    merged = torch.cat([mine, drawn])
    return merged[torch.randperm(len(merged), generator=g)]


def window_starts(counts: list[int], window: int, seed: int, epoch: int) -> list[Tensor]:
    """Per sequence of ``counts[k]`` pairs, the dataset-wide index of the first pair of each of its
    windows of ``window`` consecutive pairs in ``epoch``: non-overlapping, from an offset drawn per
    sequence and epoch (so the pairs a window boundary cuts change from epoch to epoch); a pure
    function of (seed, epoch). A sequence shorter than a window has none."""
    g = torch.Generator().manual_seed((int(seed) * 100_003 + int(epoch)) ^ 0x3A1D0)
    out, base = [], 0
    for c in counts:
        room = c - window + 1  # the starts a window fits at
        off = int(torch.randint(0, min(window, room), (1,), generator=g)) if room > 0 else 0
        out.append(torch.arange(off, room, window, dtype=torch.long) + base if room > 0
                   else torch.zeros(0, dtype=torch.long))
        base += c
    return out


class Trainer:
    """Trains one config on one split; see the module docstring."""

    def __init__(self, config: RamvoConfig, options: TrainOptions) -> None:
        self.epochs = int(options.epochs if options.epochs is not None else config.epochs)
        if self.epochs < 1:
            raise TrainError(f"--epochs must be at least 1 (got {self.epochs})")
        # --epochs is the run's config too: its config.json and checkpoints say how long it goes on
        self.cfg = config if self.epochs == config.epochs else config.replace(epochs=self.epochs)
        self.opt = options
        self.device = resolve_device(options.device, TrainError)
        self.dist = D.setup(self.device)
        self.run_dir = Path(options.out)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.history: list[dict[str, Any]] = []
        self.epoch = 0
        self.batch = 0
        self.step = 0
        self.best: dict[str, Any] = {"metric": "", "value": None, "epoch": -1}
        self._writer: Any = None
        self._last_save = time.monotonic()
        # running sums of the current epoch's step logs (checkpointed, so a mid-epoch resume
        # reports the same epoch means)
        self._epoch_sums: dict[str, float] = {}
        self._epoch_count = 0
        # CPU seconds of the current epoch's batches: the part before a resume is checkpointed,
        # so an interrupted epoch counts all of its CPU time (cpu_seconds, budget_cpu_s)
        self._epoch_cpu = 0.0
        self._cpu_start: float | None = None  # process_time() at which this epoch's count began
        # Ctrl-C/SIGTERM during an update is deferred to the end of that update, and the RNG
        # state of the last batch boundary is what an interrupt checkpoint records: a resume
        # then replays exactly what the uninterrupted run would have done
        self._in_step = False
        self._stop_requested = False
        self._half_step = False
        self._boundary_rng: dict[str, Any] | None = None
        self._init_state: dict[str, Any] | None = None  # the --init-from checkpoint, loaded early

    # ------------------------------------------------------------------ setup
    def _prepare_run_dir(self) -> None:
        last = self.ckpt_dir / "last.pt"
        if self.run_dir.exists() and any(self.run_dir.iterdir()) and not self.opt.resume:
            if last.exists():
                raise TrainError(
                    f"run folder {self.run_dir} already has a training; pass --resume to continue it "
                    "or choose another --out"
                )
        if self.opt.resume and not last.exists():
            raise TrainError(f"--resume: no checkpoint at {last}; start without --resume")
        if self.dist.is_main:
            # only checked here: the folder is created once the data and model are known good
            check_output_dir(self.run_dir, "run folder", create=False)
        self._check_rehearsal()
        # a bad --init-from (unreadable, unsafe, newer format) fails before the data is prepared
        self._init_state = load_checkpoint(self.opt.init_from) if self.opt.init_from is not None else None

    def _make_run_dir(self) -> None:
        if self.dist.is_main:
            check_output_dir(self.run_dir, "run folder")
            self.ckpt_dir.mkdir(exist_ok=True)
            for stale in self.ckpt_dir.glob(".*.pt.*.tmp"):  # temp files of a killed run
                stale.unlink(missing_ok=True)

    def _load_data(self) -> None:
        split = get_split(self.opt.split, self.opt.data)
        self.split = split
        progress = self.opt.progress and self.dist.is_main

        self.settings = PreprocessSettings(width=self.cfg.width, height=self.cfg.height)

        def cached(names: list[str]) -> list[Any]:
            return [
                build_cache(self.opt.data, n, cache_dir=self.opt.cache_dir, settings=self.settings,
                            progress=progress)
                for n in names
            ]

        self.train_seqs = cached(split.train)
        self.val_seqs = cached([n for n in split.val])
        for s in self.train_seqs:
            if s.poses is None:
                raise TrainError(f"training sequence {s.name} has no ground-truth poses (poses/{s.name}.txt)")
        self.rehearse_seqs = self._rehearsal(split, progress)
        own = sum(len(s) - 1 for s in self.train_seqs)
        self.own_pairs = own
        weights = None
        if self.rehearse_seqs:  # each pair weighted by the share of an epoch it is drawn with
            other = sum(len(s) - 1 for s in self.rehearse_seqs)
            f = self.cfg.rehearse
            weights = [(1.0 - f) / max(own, 1)] * len(self.train_seqs) + [f / other] * len(self.rehearse_seqs)
        skipping = [True] * len(self.train_seqs) + [self.cfg.skip_rehearsed] * len(self.rehearse_seqs)
        self.image_stats, self.target_stats = stats_from_sequences(
            [*self.train_seqs, *self.rehearse_seqs], skip=[self.cfg.skip_augment * s for s in skipping],
            reverse=self.cfg.reverse_augment,
            static=self.cfg.static_augment, weights=weights,
        )
        self.camera, self.fps = training_camera(self.train_seqs)
        self.train_set = PairDataset(
            [*self.train_seqs, *self.rehearse_seqs], self.image_stats, self.target_stats, flip=self.cfg.flip_augment,
            reverse=self.cfg.reverse_augment, photometric=self.cfg.photometric_augment,
            skip=self.cfg.skip_augment, static=self.cfg.static_augment, skipping=skipping,
        )
        self.val_sets = {
            s.name: PairDataset([s], self.image_stats, self.target_stats) for s in self.val_seqs if s.poses is not None
        }
        if own == 0:
            raise TrainError("the training split has no frame pairs")

    def _check_rehearsal(self) -> None:
        """The rehearsal options agree with the config (checked before any data is read)."""
        root, f = self.opt.rehearse, self.cfg.rehearse
        if root is None:
            if self.opt.rehearse_drives is not None:
                raise TrainError("--rehearse-drives names drives of --rehearse DIR: give the folder too")
            if f > 0:
                raise TrainError(f"config {self.cfg.name}: rehearse={f:g} draws that share of each epoch from "
                                 "rehearsal drives: give them (--rehearse DIR, e.g. the streets of the pretraining "
                                 "it fine-tunes) or set rehearse=0")
        elif f <= 0:
            raise TrainError(f"--rehearse {root}: config {self.cfg.name} draws none of an epoch from them "
                             "(rehearse=0); set one (e.g. --set rehearse=0.5) or leave --rehearse out")

    def _rehearsal(self, split: Any, progress: bool) -> list[Any]:
        """The cached rehearsal drives (none when the config rehearses nothing)."""
        root = self.opt.rehearse
        if root is None:
            return []
        available = list_sequences(root)
        has_poses = {n for n in available if (Path(root) / "poses" / f"{n}.txt").is_file()}
        drives = list(self.opt.rehearse_drives) if self.opt.rehearse_drives is not None else sorted(has_poses)
        missing = [d for d in drives if d not in available]
        if missing or not drives:
            raise TrainError(f"--rehearse {root}: no drive {', '.join(missing)} there" if missing else
                             f"--rehearse {root}: no drive with ground-truth poses (poses/XX.txt) there")
        unposed = [d for d in drives if d not in has_poses]
        if unposed:  # before any frame is cached
            raise TrainError(f"--rehearse {root}: drive {', '.join(unposed)} has no ground-truth poses "
                             f"(poses/{unposed[0]}.txt)")
        held = sorted(set(drives) & set([*split.val, *split.test]))
        if held:
            raise TrainError(f"--rehearse {root}: drive {', '.join(held)} is a validation or test drive of split "
                             f"{split.name}: its motion would be trained on; leave it out (--rehearse-drives)")
        return [build_cache(root, n, cache_dir=self.opt.cache_dir, settings=self.settings, progress=progress)
                for n in drives]

    def _build(self) -> None:
        torch.manual_seed(self.cfg.seed)
        np.random.seed(self.cfg.seed % (2**32))
        self.model = build_model(self.cfg).to(self.device)
        if self.opt.init_from is not None:
            state = self._init_state if self._init_state is not None else load_checkpoint(self.opt.init_from)
            self._init_state = None
            weights = state["model"]
            if self.cfg.init_units and state.get("target_stats") is not None:
                try:  # the start predicts its poses in this run's units
                    weights = weights_in_units(state, self.target_stats)
                except CheckpointError as exc:
                    raise TrainError(f"--init-from {self.opt.init_from}: init_units needs a RAM-VO regressor "
                                     f"({first_line(str(exc))}); set init_units=false") from None
            load_weights(self.model, weights, f"--init-from {self.opt.init_from} (config {self.cfg.name})",
                         TrainError)
        forward: Any = _Forward(self.model)
        if self.dist.enabled:
            from torch.nn.parallel import DistributedDataParallel as DDP

            ids = [self.dist.local_rank] if self.device.type == "cuda" else None
            forward = DDP(forward, device_ids=ids, find_unused_parameters=True)
        self.update = HybridStep(
            self.model,
            self.cfg,
            forward=forward,
            grad_hook=lambda: D.all_reduce_grads(self.update.pol_params, self.dist),
            fail=self._non_finite,
            guard=self._non_finite_guard,
        )
        self.opt_sup, self.opt_rl, self.memory = self.update.opt_sup, self.update.opt_rl, self.update.memory
        self.ema: AveragedModel | None = None
        if self.cfg.ema > 0:  # the weights validated, saved as the checkpoints' model and predicted with
            self.ema = AveragedModel(self.model, multi_avg_fn=get_ema_multi_avg_fn(self.cfg.ema), use_buffers=True)

    @property
    def eval_model(self) -> torch.nn.Module:
        """The model validation and the checkpoints' ``model`` use: the moving average with ``ema``."""
        return self.ema.module if self.ema is not None else self.model

    def _restore(self) -> None:
        state = load_checkpoint(self.ckpt_dir / "last.pt", map_location=str(self.device))
        # a field added since the run started takes its default (as in config_hash)
        try:
            saved_cfg = RamvoConfig.from_dict(state["config"]).to_dict()
        except ConfigError as exc:
            raise TrainError(f"--resume: the config saved in {self.ckpt_dir / 'last.pt'} is not valid here "
                             f"({exc}); use another --out") from None
        current = self.cfg.to_dict()
        # how long a run goes on is not what it trains: a resume may extend it (or end it sooner)
        lengths = {k: (saved_cfg[k], current[k]) for k in RUN_LENGTH_FIELDS if saved_cfg[k] != current[k]}
        for k, (was, now) in lengths.items():
            log.info("--resume: %s %s (the run started with %s)", k, now, was)
            saved_cfg[k] = now
        if saved_cfg != current:
            diff = sorted(k for k in current if saved_cfg[k] != current[k])
            raise TrainError(
                f"--resume: the run in {self.run_dir} was started with another config (differs in: "
                f"{', '.join(diff)}); resume with the same --config/--set or use another --out"
            )
        self._keep_statistics(state)
        where = f"--resume {self.ckpt_dir / 'last.pt'}"
        if self.ema is not None:
            if "train_model" not in state:
                raise TrainError(f"{where}: the checkpoint has no trained weights beside its average; use another --out")
            load_weights(self.model, state["train_model"], where, TrainError)
            load_weights(self.ema.module, state["model"], where, TrainError)
            self.ema.n_averaged.fill_(int(state.get("ema_count", 0)))
        else:
            load_weights(self.model, state["model"], where, TrainError)
        self.opt_sup.load_state_dict(state["opt_sup"])
        if self.opt_rl is not None and state.get("opt_rl") is not None:
            self.opt_rl.load_state_dict(state["opt_rl"])
        if state.get("ppo_memory"):
            self.memory.load_state_dict(state["ppo_memory"])
        self.epoch = int(state["epoch"])
        self.batch = int(state["batch"])
        self.step = int(state["step"])
        self.best = dict(state["best"])
        self.history = list(state.get("history", []))
        self._epoch_sums = {str(k): float(v) for k, v in state.get("epoch_sums", {}).items()}
        self._epoch_count = int(state.get("epoch_count", 0))
        self._epoch_cpu = float(state.get("epoch_cpu_seconds", 0.0))
        set_rng_state(state["rng"])
        log.info("resumed %s at epoch %d, batch %d", self.run_dir, self.epoch, self.batch)

    def _keep_statistics(self, state: dict[str, Any]) -> None:
        """A resumed run normalises as it began: the checkpoint's image and target statistics
        replace those computed now, if they differ (other data, or a ramvo whose statistics
        changed since the run started)."""
        if (state["image_stats"] == self.image_stats.to_dict()
                and state["target_stats"] == self.target_stats.to_dict()):
            return
        saved_image = ImageStats.from_dict(state["image_stats"])
        saved_target = TargetStats.from_dict(state["target_stats"])
        log.warning("--resume: the data's statistics differ from those %s started with; "
                    "keeping the run's own", self.run_dir)
        self.image_stats, self.target_stats = saved_image, saved_target
        for ds in [self.train_set, *self.val_sets.values()]:
            ds.image_stats, ds.target_stats = saved_image, saved_target

    # ------------------------------------------------------------ checkpoints
    def state(self, rng: dict[str, Any] | None = None) -> dict[str, Any]:
        extra: dict[str, Any] = {}
        if self.ema is not None:
            extra = {"train_model": self.model.state_dict(), "ema_count": int(self.ema.n_averaged)}
        return {
            **extra,
            "config": self.cfg.to_dict(),
            "model": self.eval_model.state_dict(),
            "opt_sup": self.opt_sup.state_dict(),
            "opt_rl": self.opt_rl.state_dict() if self.opt_rl is not None else None,
            "ppo_memory": self.memory.state_dict(),
            "image_stats": self.image_stats.to_dict(),
            "target_stats": self.target_stats.to_dict(),
            "epoch": self.epoch,
            "batch": self.batch,
            "step": self.step,
            "best": dict(self.best),
            "rng": rng if rng is not None else rng_state(),
            "history": list(self.history),
            "epoch_sums": dict(self._epoch_sums),
            "epoch_count": self._epoch_count,
            "epoch_cpu_seconds": self._epoch_cpu_seconds(),
            "split": self.opt.split,
            "rehearse": [str(self.opt.rehearse), [s.name for s in self.rehearse_seqs]] if self.rehearse_seqs else None,
            "preprocess": self.settings.to_dict(),
            "camera": self.camera.to_dict() if self.camera is not None else None,
            "fps": self.fps,
        }

    def _epoch_cpu_seconds(self) -> float:
        """CPU seconds of the current epoch's batches so far, those before a resume included."""
        return self._epoch_cpu if self._cpu_start is None else time.process_time() - self._cpu_start

    def save(self, name: str = "last.pt", rng: dict[str, Any] | None = None) -> Path:
        path = self.ckpt_dir / name
        if self.dist.is_main:
            self._check_finite_weights()
            save_checkpoint(path, self.state(rng))
        self._last_save = time.monotonic()
        return path

    # ------------------------------------------------------------------ train
    def rl_active(self) -> bool:
        cfg = self.cfg
        return cfg.rl != "none" and cfg.policy == "learned" and cfg.glimpses > 1 and self.epoch >= cfg.rl_start_epoch

    def _batches(self) -> list[Tensor]:
        """The epoch's batches: windows of ``window`` consecutive pairs (1: the pairs one by one) of the
        training drives and, with rehearsal, that share of the epoch's windows from the rehearsal
        drives, shuffled window by window, whole windows a batch."""
        W, cfg = self.cfg.window, self.cfg
        starts = window_starts([len(s) - 1 for s in self.train_set.sequences], W, cfg.seed, self.epoch)
        own = torch.cat(starts[: len(self.train_seqs)])
        other = torch.cat(starts[len(self.train_seqs):]) if self.rehearse_seqs else own[:0]
        if len(own) == 0:
            raise TrainError(f"window={W} is longer than every training drive ({self.own_pairs} pairs in all); "
                             "set a shorter --set window=...")
        if self.rehearse_seqs and len(other) == 0:
            raise TrainError(f"window={W} is longer than every rehearsal drive; set a shorter --set window=...")
        if self.rehearse_seqs:
            order = rehearsal_order(len(own), len(other), cfg.rehearse, cfg.seed, self.epoch)
        else:
            order = epoch_order(len(own), cfg.seed, self.epoch)
        first = torch.cat([own, other])[order[self.dist.rank :: self.dist.world_size]]
        per_batch = cfg.batch_size // W
        pairs = (first[:, None] + torch.arange(W)).reshape(-1, W)
        batches = [pairs[i : i + per_batch].reshape(-1) for i in range(0, len(pairs), per_batch)]
        if self.opt.max_batches_per_epoch is not None:
            batches = batches[: self.opt.max_batches_per_epoch]
        return batches

    def _loader(self, batches: list[Tensor]) -> Any:
        from torch.utils.data import DataLoader

        workers = 0 if self.opt.deterministic else self.cfg.num_workers
        if workers == 0:
            return self._in_process(batches)
        if self.cfg.window > 1:  # whole batches read in the workers, so a window shares its flip
            return DataLoader(
                _WindowBatches(self.train_set, batches, self.cfg.window),
                batch_size=None,
                num_workers=workers,
                generator=torch.Generator().manual_seed(self.cfg.seed + self.epoch),
                persistent_workers=False,
            )
        return DataLoader(
            self.train_set,
            batch_sampler=[b.tolist() for b in batches],
            num_workers=workers,
            generator=torch.Generator().manual_seed(self.cfg.seed + self.epoch),
            persistent_workers=False,
        )

    def _in_process(self, batches: list[Tensor]) -> Iterator[tuple[Tensor, Tensor]]:
        """Batches read in this process into one reused buffer (same items and flips as a DataLoader).

        Each batch is overwritten by the next, which is read only after the
        update on it has finished (nothing keeps the images past the update).
        """
        buffer: Tensor | None = None
        for b in batches:
            if buffer is None:
                pair, target = self.train_set.batch(b.tolist(), window=self.cfg.window)
                buffer = pair
            else:
                pair, target = self.train_set.batch(b.tolist(), out=buffer, window=self.cfg.window)
            yield pair, target

    def train_step(self, pair: Tensor, target: Tensor) -> dict[str, float]:
        """One hybrid update (:class:`ramvo.train.step.HybridStep`) on a batch."""
        pair = pair.to(self.device, non_blocking=True)
        target = target.to(self.device, non_blocking=True)
        logs = self.update(pair, target, self.rl_active())
        if self.ema is not None:
            self.ema.update_parameters(self.model)
        self.step += 1
        return logs

    def _non_finite(self, what: str) -> TrainError:
        """The error that stops training at the current update (numbered from 1)."""
        return TrainError(
            f"non-finite {what} at step {self.step + 1} (epoch {self.epoch + 1}, batch {self.batch + 1}); "
            f"{self._kept()}; try a lower --set lr=..., --set grad_clip=1.0, or --detect-anomaly to find "
            "the operation"
        )

    def _kept(self) -> str:
        last = self.ckpt_dir / "last.pt"
        return f"the last good checkpoint {last} is kept" if last.exists() else "no checkpoint was written yet"

    @contextmanager
    def _non_finite_guard(self) -> Iterator[None]:
        """NaN weights reach the policy's Normal distribution, whose check raises ValueError."""
        try:
            yield
        except ValueError as exc:
            if "invalid values" not in str(exc):
                raise
            raise self._non_finite("policy parameters (the glimpse distribution got NaN)") from None

    def _check_finite_weights(self) -> None:
        bad = [n for n, p in self.model.named_parameters() if not bool(torch.isfinite(p).all())]
        if bad:
            raise TrainError(
                f"the weights became non-finite by step {self.step} ({', '.join(bad[:3])}"
                f"{'...' if len(bad) > 3 else ''}); not saved: {self._kept()}; try a lower --set lr=..., "
                "--set grad_clip=1.0, or --detect-anomaly"
            )

    def train_epoch(self) -> dict[str, float]:
        self.model.train()
        batches = self._batches()
        start = self.batch
        if start == 0:
            self._epoch_sums, self._epoch_count = {}, 0
        sums = self._epoch_sums
        self._boundary_rng = rng_state()
        loader = self._loader(batches[start:])
        bar = progress_bar(
            total=len(batches),
            initial=start,
            desc=f"epoch {self.epoch + 1}/{self.epochs}",
            disable=not (self.opt.progress and self.dist.is_main),
            unit="batch",
            leave=False,
        )
        anomaly = torch.autograd.detect_anomaly() if self.opt.detect_anomaly else nullcontext()
        with anomaly, bar:
            for pair, target in loader:
                self._in_step = True
                try:
                    logs = self.train_step(pair, target)
                    self.batch += 1
                    self._epoch_count += 1
                    for k, v in logs.items():
                        sums[k] = sums.get(k, 0.0) + v
                    self._boundary_rng = rng_state()
                finally:
                    self._in_step = False
                if self._stop_requested:
                    raise KeyboardInterrupt
                bar.update(1)
                bar.set_postfix(loss=f"{logs['loss']:.4f}", R=f"{logs['reward']:.3f}")
                if self._writer is not None and self.step % 10 == 0:
                    for k, v in logs.items():
                        self._writer.add_scalar(f"train_step/{k}", v, self.step)
                if time.monotonic() - self._last_save > self.opt.checkpoint_seconds:
                    self.save()
        means = {k: D.all_reduce_mean(v / max(self._epoch_count, 1), self.dist) for k, v in sums.items()}
        return means

    # ------------------------------------------------------------- validation
    @torch.no_grad()
    def validate(self) -> dict[str, Any]:
        model = self.eval_model
        model.eval()
        per_seq: dict[str, Any] = {}
        (self.run_dir / "val").mkdir(exist_ok=True)
        for name, ds in self.val_sets.items():
            vectors, loss = predict_dataset(model, ds, self.target_stats, self.device, batch_size=16)
            pred = integrate_targets(vectors)
            gt = ds.sequences[0].poses
            gt = rebase(gt)
            res = evaluate(gt, pred, align="se3").to_dict()
            res["loss"] = loss
            per_seq[name] = res
            write_kitti(self.run_dir / "val" / f"{name}.txt", pred)
        self.model.train()
        if not per_seq:
            return {}
        keys = ("t_rel", "r_rel", "ate", "rpe_trans", "rpe_rot", "loss")
        out: dict[str, Any] = {}
        for k in keys:
            vals = [r[k] for r in per_seq.values() if r.get(k) is not None]
            out[f"val_{k}"] = float(np.mean(vals)) if vals else None
        return out

    def _select_value(self, val: dict[str, Any]) -> tuple[str, float | None]:
        """The model-selection metric: validation t_rel when defined, else RPE, else loss."""
        if val.get("val_t_rel") is not None:
            return "val_t_rel", val["val_t_rel"]
        if val.get("val_rpe_trans") is not None and val.get("val_rpe_rot") is not None:
            # translation RMSE (m) + rotation RMSE (deg): both per frame, same order of size on KITTI
            return "val_rpe_sum", float(val["val_rpe_trans"] + val["val_rpe_rot"])
        return "val_loss", val.get("val_loss")

    # ------------------------------------------------------------------- main
    def budget_spent(self, pending: float = 0.0) -> bool:
        """Whether the run has used its ``budget_cpu_s`` (with ``pending`` seconds of an epoch
        not yet in the history)."""
        return budget_spent(self.cfg, self.history, pending)

    def run(self) -> TrainResult:
        self._prepare_run_dir()
        self._load_data()
        self._build()
        self._make_run_dir()
        if self.opt.resume:
            self._restore()
        if self.opt.deterministic:
            torch.use_deterministic_algorithms(True)
        if self.dist.is_main:
            with atomic_open(self.run_dir / "config.json") as fh:
                json.dump(self.cfg.to_dict(), fh, indent=2)
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._writer = SummaryWriter(str(self.run_dir / "tb"))
            except Exception:  # noqa: BLE001 - TensorBoard is optional at run time
                self._writer = None
        interrupted = False
        signals = (signal.SIGINT, signal.SIGTERM)
        old_handlers = {s: signal.getsignal(s) for s in signals}
        # between the end of an epoch's batches and its last.pt: what to save if interrupted there
        closing: tuple[int, int, dict[str, Any], int, dict[str, Any] | None, float] | None = None

        def _interrupt(signum: int, frame: Any) -> None:  # SIGTERM behaves like Ctrl-C
            if self._in_step and not self.dist.enabled:
                if not self._stop_requested:
                    self._stop_requested = True  # stop after this update
                    return
                self._half_step = True  # a second Ctrl-C stops at once, inside the update
            raise KeyboardInterrupt

        if self.dist.is_main:
            try:
                for s in signals:
                    signal.signal(s, _interrupt)
            except ValueError:  # not the main thread
                pass
        try:
            while self.epoch < self.epochs and not self.budget_spent():
                t0 = time.monotonic()
                self._cpu_start = time.process_time() - self._epoch_cpu
                rl_this_epoch = self.rl_active()
                train_logs = self.train_epoch()
                cpu_seconds = time.process_time() - self._cpu_start
                self._cpu_start, self._epoch_cpu = None, 0.0
                closing = (self.epoch, self.batch, dict(self.best), len(self.history), self._boundary_rng,
                           cpu_seconds)
                self.epoch += 1
                self.batch = 0
                record: dict[str, Any] = {"epoch": self.epoch, "step": self.step, **train_logs}
                record["seconds"] = time.monotonic() - t0
                record["cpu_seconds"] = cpu_seconds
                record["rl"] = rl_this_epoch
                final = self.epoch == self.epochs or self.budget_spent(cpu_seconds)
                do_val = self.dist.is_main and (self.epoch % max(1, self.cfg.val_every) == 0 or final)
                if do_val and self.val_sets:
                    record.update(self.validate())
                    metric, value = self._select_value(record)
                    record["select_metric"] = metric
                    improved = value is not None and (self.best["value"] is None or value < self.best["value"]
                                                      or self.best["metric"] != metric)
                    if improved:
                        self.best = {"metric": metric, "value": value, "epoch": self.epoch}
                self.history.append(record)
                if self.dist.is_main:
                    self._log_epoch(record)
                    # best.pt before last.pt: a run killed in between redoes this epoch's end on resume
                    if self.best["epoch"] == self.epoch or not (self.ckpt_dir / "best.pt").exists():
                        self.save("best.pt")
                    self.save("last.pt")
                closing = None
                self._boundary_rng = None  # the state of last.pt is the current one until the next batch
                if self.opt.on_epoch_end is not None:
                    self.opt.on_epoch_end(record)
        except KeyboardInterrupt:
            interrupted = True
            if self.dist.is_main:
                last = self.ckpt_dir / "last.pt"
                if self._half_step:  # a second Ctrl-C inside an update: its state is half-applied
                    kept = f"kept the previous checkpoint {last}" if last.exists() else "no checkpoint was saved"
                    log.warning("interrupted during an update: %s (resume with --resume)", kept)
                    raise
                rng = self._boundary_rng
                if closing is not None:  # during validation or the epoch's saves: redo them on resume
                    self.epoch, self.batch, self.best, rng = closing[0], closing[1], closing[2], closing[4]
                    self._epoch_cpu = closing[5]
                    del self.history[closing[3]:]
                path = self.save("last.pt", rng=rng)
                log.warning("interrupted: checkpoint saved to %s (resume with --resume)", path)
            raise
        finally:
            self._in_step = False
            if self.dist.is_main:
                try:
                    for s, h in old_handlers.items():
                        signal.signal(s, h)
                except ValueError:
                    pass
            if self._writer is not None:
                self._writer.close()
            if not interrupted:
                D.barrier(self.dist)
            D.teardown(self.dist)
        return TrainResult(self.run_dir, self.ckpt_dir / "last.pt", self.ckpt_dir / "best.pt", self.history)

    def _log_epoch(self, record: dict[str, Any]) -> None:
        # rewritten whole (temp file + rename) from the history that the checkpoints hold, so
        # that a killed or resumed run never leaves a half or a repeated line
        with atomic_open(self.run_dir / "history.jsonl", encoding="utf-8") as fh:
            for rec in self.history:
                fh.write(json.dumps({k: finite(v) for k, v in rec.items()}) + "\n")
        if self._writer is not None:
            for k, v in record.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None and math.isfinite(v):
                    self._writer.add_scalar(f"epoch/{k}", v, self.epoch)
            self._writer.flush()
        parts = [f"epoch {record['epoch']}/{self.epochs}", f"loss {record.get('loss', float('nan')):.4f}",
                 f"reward {record.get('reward', float('nan')):.3f}"]
        for k in ("val_t_rel", "val_r_rel", "val_rpe_trans", "val_rpe_rot", "val_ate"):
            if record.get(k) is not None:
                parts.append(f"{k} {record[k]:.3f}")
        parts.append(f"{record['seconds']:.0f}s")
        log.info(" | ".join(parts))


class _WindowBatches(Dataset):
    """Batch ``i`` of an epoch's window batches as one item (the data loader's workers read whole
    batches, so the pairs of a window share their augmentation as in the trainer's own process)."""

    def __init__(self, dataset: PairDataset, batches: list[Tensor], window: int) -> None:
        self.dataset, self.batches, self.window = dataset, [b.tolist() for b in batches], window

    def __len__(self) -> int:
        return len(self.batches)

    def __getitem__(self, i: int) -> tuple[Tensor, Tensor]:
        return self.dataset.batch(self.batches[i], window=self.window)


def train(config: RamvoConfig, options: TrainOptions) -> TrainResult:
    """Train ``config`` as described by ``options``; see :class:`Trainer`."""
    return Trainer(config, options).run()
