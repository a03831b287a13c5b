"""Model and training configurations: one frozen dataclass and the named presets.

Every hyper-parameter lives in :class:`RamvoConfig`; its defaults are the paper's
(8 glimpses of 3 scales at 32 px, 2 stacked LSTMs of 1024 units, batch 128,
Adam 1e-4 / 1e-6, 400 epochs). The presets in :data:`PRESETS` are the paper's
experiments (the number-of-observations and the PPO tables) plus a small
``demo`` config for CPU runs.

    >>> cfg = get_config("ppo-256", ["epochs=10", "flip_augment=true"])
    >>> cfg.hidden, cfg.epochs, cfg.rl
    (256, 10, 'ppo')

This module imports only the standard library.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import typing
import warnings
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from ramvo.errors import ConfigError

MODELS = ("ramvo", "deepvo")
POLICIES = ("learned", "random", "center", "spread")
FIRST_LOCATIONS = ("random", "center", "policy")
RL_ALGORITHMS = ("none", "reinforce", "ppo")
INITS = ("he", "default")
PRECISIONS = ("fp32", "bf16", "auto")
UPPER_LIMITS = {"hidden": 65536, "glimpses": 1024, "patch": 1024, "height": 16384, "width": 16384,
                "batch_size": 1 << 20, "rollouts": 1024, "predict_rollouts": 1024,
                "window": 4096}
"""The largest value of each size field (beyond them tensors would not fit any machine)."""


@dataclass(frozen=True)
class RamvoConfig:
    """Everything that defines a model and how it is trained.

    Frozen: derive variants with :meth:`replace`. Values are checked on
    construction (:meth:`validate`), so an invalid config cannot exist.
    """

    # ---- identity -----------------------------------------------------------
    name: str = "custom"
    """Preset name (or "custom"); used in run names together with :meth:`config_hash`."""
    model: str = "ramvo"
    """Architecture: "ramvo" (this model) or "deepvo" (full-image baseline sharing the trainer)."""

    # ---- model --------------------------------------------------------------
    hidden: int = 1024
    """Hidden units of each of the two stacked LSTM layers of the core network (256, 512, 1024)."""
    glimpses: int = 8
    """Number of glimpses T taken per image pair."""
    patch: int = 32
    """Side in pixels of the smallest patch; every scale is pooled to this side (multiple of 8)."""
    scales: int = 3
    """Patches per glimpse, of side patch * 2**k for k < scales (32, 64, 128 px), pooled to `patch`."""
    height: int = 360
    """Input image height in pixels (the paper resizes KITTI to 1200x360)."""
    width: int = 1200
    """Input image width in pixels."""
    policy: str = "learned"
    """Where glimpses 2..T look: "learned" (Gaussian locator), "random" (uniform), "center", or
    "spread" (a fixed low-discrepancy layout of T points, jittered by N(0, std_init^2) in training)."""
    first_location: str = "random"
    """Where the first glimpse looks: "random" (uniform, as in the paper), "center", or "policy"
    (placed by the policy like the others: the learned locator reading the empty core state, or
    the spread layout's first point)."""
    anchored: bool = False
    """Learned policy only: the mean of glimpse t is a per-step anchor a_t (initialised at the spread
    layout, learned by RL) moved by a state-dependent offset, mean = tanh(atanh(a_t) + f(h))."""
    rl: str = "reinforce"
    """Policy training: "none", "reinforce" (with a baseline) or "ppo" (clipped surrogate)."""
    road_glimpse: bool = False
    """The last glimpse looks at the road just ahead instead of where the policy or layout would
    put it: the bottom centre of the frame, ``ramvo.model.ramvo.ROAD_POINT`` (its 128 px patch ends
    at the frame's bottom edge), jittered by N(0, std_init^2) like the spread layout, and no
    policy action. The road's image motion, seen from the camera's fixed height, is a metric cue
    to the step length that does not depend on the scene around it."""
    std_init: float = 0.17
    """Initial std of the location policy, in location units ([-1, 1] spans the image)."""
    std_min: float = 0.01
    """Lower bound of the learned policy standard deviation."""
    std_max: float = 0.5
    """Upper bound of the learned policy standard deviation."""
    init: str = "he"
    """Weight init: "he" (Kaiming convs and linears) or "default" (PyTorch's); LSTMs always orthogonal."""
    glimpse_norm: bool = True
    """LayerNorm (no affine parameters) on the "what" vector before the product with "where"."""
    uncertainty: bool = False
    """ESP-VO (model "deepvo" only): a second head predicts the log-variance of each pose
    component and training minimises the Gaussian negative log-likelihood instead of the MSE."""

    # ---- prediction ---------------------------------------------------------
    predict_rollouts: int = 1
    """Rollouts averaged per pair at prediction (validation, ``ramvo predict``, ONNX): each samples
    the policy as in training, from draws fixed by ``predict_seed`` (the same for every pair, so
    predictions are repeatable and exportable); 0 = the deterministic policy (its means)."""
    predict_seed: int = 0
    """Seed of the prediction rollouts' draws."""

    # ---- optimisation -------------------------------------------------------
    epochs: int = 400
    """Training epochs (no early stopping, no learning-rate decay)."""
    budget_cpu_s: float = 0.0
    """Training budget in CPU seconds (every thread of the training process, training epochs only,
    validation excluded): training ends with the epoch that reaches it, before ``epochs`` if need
    be (0 = no budget). ``ramvo experiment budget`` gives each model the same budget."""
    batch_size: int = 128
    """Image pairs per supervised update."""
    lr: float = 1e-4
    """Adam learning rate of the supervised part (glimpse, core, regressor)."""
    rl_lr: float = 1e-6
    """Adam learning rate of the policy part (locator, baseliner)."""
    rot_weight: float = 1.0
    """Weight k of the rotation term in the loss L = |p_hat - p|^2 + k |phi_hat - phi|^2."""
    grad_clip: float = 1.0
    """Maximum global gradient norm of each optimizer step (0 = no clipping)."""
    rl_start_epoch: int = 0
    """Curriculum: epochs before this one train the supervised part only."""
    rollouts: int = 1
    """Sampled rollouts of each training pair (K). With K >= 2 the policy's advantage of a rollout
    is its reward minus the mean reward of the pair's other K-1 rollouts (leave-one-out), which
    removes how hard the pair is from the policy gradient; the pose loss averages the K."""
    weight_decay: float = 0.0
    """Decoupled weight decay (AdamW) of the supervised part."""
    ppo_updates: int = 20
    """PPO policy updates per supervised update (the paper's 20:1 refinement)."""
    ppo_clip: float = 0.2
    """PPO ratio clipping epsilon."""
    ppo_memory: int = 1
    """Number of most recent supervised batches kept in the PPO replay memory."""
    entropy_coef: float = 0.0
    """Weight of the policy entropy bonus in the RL loss."""
    step_loss: float = 0.0
    """RAM-VO only: weight w of a deep-supervision term, the pose loss of the regressor reading the
    core state after each glimpse but the last, averaged over those glimpses and added to the
    supervised loss as w times it (0 = the paper: the last state only). Prediction still reads
    the last state."""
    init_units: bool = False
    """With ``--init-from``: convert the starting weights' regressor to output this run's units (its
    target statistics) before training, so the fine-tuning starts at the start's own predictions
    instead of first re-learning their scale (:func:`ramvo.train.blend.renormalise_output`; RAM-VO)."""
    ema: float = 0.0
    """Decay of an exponential moving average of the weights, updated after every update (0 = off,
    the paper). With it, validation, the checkpoints' ``model`` and every prediction from them use
    the average; the weights being trained are kept beside it for resuming. 0.99 averages over
    about the last 100 updates."""
    window: int = 1
    """Consecutive pairs of one drive a training batch is made of, in windows of this many (1 = the
    paper: pairs drawn one by one). A window's pairs share their flip and reversal, so they are one
    stretch of one drive, mirrored or not; ``batch_size`` must be a multiple of it."""
    window_loss: float = 0.0
    """Weight of the loss on each window's summed motion (needs ``window`` >= 2): the squared error of
    the sum of its pairs' normalised poses, divided by ``window``, ``MSE(xyz) + k MSE(rpy)`` as per
    pair. Errors independent from pair to pair cost the same as in the pair loss; an error that
    persists along the window (a gentle curve read as straight, a slowing car read at its usual
    speed) costs ``window`` times more, as it does in the accumulated heading and distance the
    devkit measures (0 = off)."""
    flip_augment: bool = False
    """Augment training pairs with horizontal flips (pose mirrored accordingly)."""
    reverse_augment: bool = False
    """Augment training pairs with time reversal (frames swapped, target the inverse motion)."""
    photometric_augment: float = 0.0
    """Strength s of a per-frame gain and offset in the z-scored images: x' = (1 + a) x + b with
    a, b uniform in [-s, s] (0 = off); the pose label is unchanged."""
    skip_augment: float = 0.0
    """Probability that a training pair skips a frame: frames t and t+2, the target their exact
    composed motion (the same street twice as fast; widens the speeds seen in training; 0 = off)."""
    skip_rehearsed: bool = True
    """Whether the rehearsed synthetic pairs (``rehearse``) skip frames too; False: only the real
    training drives' pairs do (``skip_augment`` of them)."""
    static_augment: float = 0.0
    """Probability that a training pair is one frame shown twice, the target the identity (what a
    camera that does not move sees; asks the model to compare its two frames; 0 = off)."""
    rehearse: float = 0.0
    """Fraction of each training epoch's pairs drawn from rehearsal drives (``--rehearse DIR``:
    the synthetic streets of a pretraining) instead of the training drives; the epoch keeps the
    training drives' pair count (0 = off: a fine-tuning sees only its own drives)."""
    val_every: int = 5
    """Validate every this many epochs."""
    seed: int = 0
    """Seed of every random generator of a run."""
    num_workers: int = 2
    """Data-loader worker processes."""
    precision: str = "fp32"
    """Training arithmetic: "fp32"; "bf16" (the forward under bfloat16 autocast: convolutions and
    matmuls in bfloat16, about 1.7x faster on CPUs with AMX, 1.6x slower on CPUs without native
    bfloat16; losses, gradients, optimizer and weights stay float32); or "auto": bf16 on a CPU with
    AMX or AVX512-BF16, fp32 on other CPUs and on CUDA (:func:`ramvo.device.training_precision`).
    Prediction always runs in float32."""

    def __post_init__(self) -> None:
        hints = _field_types()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            expected = hints[f.name]
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                object.__setattr__(self, f.name, float(value))
            elif not _has_type(value, expected):
                raise ConfigError(
                    f"config field {f.name!r} must be {expected.__name__}, got {value!r} "
                    f"({type(value).__name__}); fix the value passed for {f.name!r}"
                )
        self.validate()

    # ---- checks -------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`ConfigError` on an impossible combination of values."""

        def fail(message: str) -> None:
            raise ConfigError(f"config {self.name!r}: {message}")

        def choice(key: str, options: tuple[str, ...]) -> None:
            if getattr(self, key) not in options:
                fail(f"{key}={getattr(self, key)!r} is not one of {', '.join(options)}")

        choice("model", MODELS)
        choice("policy", POLICIES)
        choice("first_location", FIRST_LOCATIONS)
        choice("rl", RL_ALGORITHMS)
        choice("init", INITS)
        choice("precision", PRECISIONS)
        if not self.name:
            fail("name must not be empty")
        positive = ("hidden", "glimpses", "patch", "height", "width", "epochs", "batch_size",
                    "ppo_updates", "ppo_memory", "val_every", "rollouts", "window")
        for key in positive:
            if getattr(self, key) < 1:
                fail(f"{key}={getattr(self, key)} must be >= 1")
        for key in ("rl_start_epoch", "seed", "num_workers", "grad_clip", "rot_weight",
                    "entropy_coef", "predict_rollouts", "predict_seed", "weight_decay",
                    "photometric_augment", "budget_cpu_s", "step_loss", "skip_augment",
                    "static_augment", "rehearse", "window_loss", "ema"):
            if getattr(self, key) < 0:
                fail(f"{key}={getattr(self, key)} must be >= 0")
        for key in ("lr", "rl_lr"):
            if not getattr(self, key) > 0:
                fail(f"{key}={getattr(self, key)} must be > 0")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                fail(f"{f.name}={value} must be a finite number")
        for key, most in UPPER_LIMITS.items():
            if getattr(self, key) > most:
                fail(f"{key}={getattr(self, key)} is more than this implementation allows ({most})")
        if self.patch % 8:
            fail(f"patch={self.patch} must be a multiple of 8 (the glimpse CNNs stride by 8)")
        if not 1 <= self.scales <= 3:
            fail(f"scales={self.scales} must be 1, 2 or 3 (one CNN pipeline per scale)")
        if not 0 < self.std_min < self.std_init < self.std_max:
            fail(f"need 0 < std_min < std_init < std_max, got {self.std_min}, {self.std_init}, "
                 f"{self.std_max}")
        if not 0 < self.ppo_clip < 1:
            fail(f"ppo_clip={self.ppo_clip} must be in (0, 1)")
        if self.model == "deepvo" and (self.rl != "none" or self.policy != "center"):
            fail("model 'deepvo' has no attention: set policy=center, first_location=center, rl=none")
        if self.uncertainty and self.model != "deepvo":
            fail("uncertainty (the ESP-VO head) exists for model 'deepvo' only")
        if self.policy == "center" and self.first_location != "center":
            fail("policy 'center' looks only at the centre: set first_location=center")
        if self.policy == "spread" and self.first_location != "policy":
            fail("policy 'spread' places every glimpse on its layout: set first_location=policy")
        if self.first_location == "policy" and self.policy not in ("learned", "spread"):
            fail(f"first_location=policy needs a policy that places glimpses (learned or spread), "
                 f"not {self.policy!r}")
        if self.anchored and self.policy != "learned":
            fail("anchored is a property of the learned policy: set policy=learned or anchored=false")
        if self.photometric_augment >= 1:
            fail(f"photometric_augment={self.photometric_augment} must be below 1 (a gain of 0 "
                 "would blank the frame)")
        if self.skip_augment > 1:
            fail(f"skip_augment={self.skip_augment} is a probability: at most 1")
        if self.static_augment > 1:
            fail(f"static_augment={self.static_augment} is a probability: at most 1")
        if self.rehearse >= 1:
            fail(f"rehearse={self.rehearse} is the fraction of an epoch drawn from the rehearsal drives: "
                 "below 1 (the training drives keep the rest)")
        if self.ema >= 1:
            fail(f"ema={self.ema:g} is the decay of a moving average of the weights: below 1 (e.g. 0.99), 0 = off")
        if self.window > 1 and self.batch_size % self.window:
            fail(f"batch_size={self.batch_size} must be a multiple of window={self.window} (a batch holds whole "
                 "windows of consecutive pairs)")
        if self.window_loss > 0 and self.window < 2:
            fail(f"window_loss={self.window_loss:g} is a loss on windows of consecutive pairs: set window >= 2 "
                 "(e.g. --set window=8) or window_loss=0")
        if self.road_glimpse and self.model != "ramvo":
            fail("road_glimpse places a glimpse of model 'ramvo'; set road_glimpse=false")
        if (self.road_glimpse and self.policy == "learned" and self.rl != "none"
                and self.glimpses - (0 if self.first_location == "policy" else 1) < 2):
            fail(f"with road_glimpse the last of {self.glimpses} glimpses is the road's: the policy places none; "
                 "take more glimpses or set rl=none")
        if self.policy != "learned" and self.rl != "none":
            fail(f"policy {self.policy!r} has nothing to learn: set rl=none (or policy=learned)")
        if self.policy == "learned" and self.glimpses == 1 and self.first_location != "policy":
            fail("policy 'learned' with glimpses=1 never uses the locator: "
                 "set glimpses >= 2 or policy=random/center with rl=none")
        if self.policy == "learned" and self.rl == "none":
            warnings.warn(f"config {self.name!r}: policy 'learned' with rl=none keeps the "
                          "locator at its initial weights", stacklevel=3)
        if self.step_loss > 0 and (self.model != "ramvo" or self.glimpses == 1):
            warnings.warn(f"config {self.name!r}: step_loss={self.step_loss} has no effect "
                          f"({'one glimpse' if self.model == 'ramvo' else 'a whole-image model'}: "
                          "no state before the last to supervise)", stacklevel=3)
        if self.rl != "none" and self.rl_start_epoch >= self.epochs:
            warnings.warn(f"config {self.name!r}: rl_start_epoch={self.rl_start_epoch} >= "
                          f"epochs={self.epochs}, the policy is never trained", stacklevel=3)

    # ---- conversions --------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """All fields as a plain JSON-serialisable dict (field order)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RamvoConfig:
        """Build from a dict (e.g. a checkpoint's); missing keys take the defaults."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"a config must be a mapping of field names to values, got {type(d).__name__}")
        unknown = sorted(set(d) - set(field_names()))
        if unknown:
            raise ConfigError(f"unknown config key(s) {', '.join(unknown)}; "
                              f"valid keys: {', '.join(field_names())}")
        return cls(**dict(d))

    def replace(self, **changes: Any) -> RamvoConfig:
        """A copy with some fields changed (validated like any new config)."""
        unknown = sorted(set(changes) - set(field_names()))
        if unknown:
            raise ConfigError(f"unknown config key(s) {', '.join(unknown)}; "
                              f"valid keys: {', '.join(field_names())}")
        return dataclasses.replace(self, **changes)

    def changed_fields(self) -> dict[str, Any]:
        """The fields whose value differs from :class:`RamvoConfig`'s defaults."""
        defaults = _default_dict()
        return {k: v for k, v in self.to_dict().items() if v != defaults[k]}

    def config_hash(self) -> str:
        """8 hex digits of the sha1 of the canonical JSON of :meth:`changed_fields`.

        Two configs with the same values have the same hash. Only the fields that
        differ from the defaults enter it, so a field added to the config later
        (with a default that keeps the old behaviour) leaves the names of
        existing runs unchanged; changing a default, in turn, renames the runs
        that relied on it.
        """
        canonical = json.dumps(self.changed_fields(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(canonical.encode("utf-8")).hexdigest()[:8]

    def section(self, name: str) -> dict[str, Any]:
        """The fields of one section (:data:`SECTIONS`) and their values."""
        if name not in SECTIONS:
            raise ConfigError(f"unknown config section {name!r}; sections: {', '.join(SECTIONS)}")
        return {key: getattr(self, key) for key in SECTIONS[name]}

    def describe(self) -> str:
        """One line: the preset's description (while the config is that preset), or a summary."""
        if self.name in DESCRIPTIONS and PRESETS.get(self.name) == self:
            return DESCRIPTIONS[self.name]
        return f"{self.glimpses} glimpses, H={self.hidden}, policy {self.policy}, rl {self.rl}"


def field_names() -> list[str]:
    """Names of every config field, in declaration order."""
    return [f.name for f in dataclasses.fields(RamvoConfig)]


@functools.lru_cache(maxsize=1)
def _default_dict() -> dict[str, Any]:
    return RamvoConfig().to_dict()


def _field_types() -> dict[str, type]:
    hints = typing.get_type_hints(RamvoConfig)
    return {f.name: hints[f.name] for f in dataclasses.fields(RamvoConfig)}


def _has_type(value: Any, expected: type) -> bool:
    if expected is bool:
        return isinstance(value, bool)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if expected is float:
        return isinstance(value, float)
    return isinstance(value, expected)


# ---- presets ----------------------------------------------------------------

_PAPER = RamvoConfig()


def _preset(name: str, description: str, **changes: Any) -> RamvoConfig:
    DESCRIPTIONS[name] = description
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return dataclasses.replace(_PAPER, name=name, **changes)


DESCRIPTIONS: dict[str, str] = {}

# Section fragments the presets compose (one group of fields each; see SECTIONS).
_PPO = dict(rl="ppo")
"""RL: PPO with the paper's 20:1 refinement, instead of REINFORCE."""
_NO_POLICY = dict(rl="none")
_ANCHORED = dict(first_location="policy", anchored=True, std_init=0.03, std_max=0.1)
"""Policy: an anchored learned policy that places every glimpse, with a narrow std."""
_CPU_TRAINING = dict(batch_size=16, lr=3e-4, flip_augment=True, photometric_augment=0.1, val_every=1,
                     num_workers=0)
"""Training and data: small batches for a CPU, flips and photometric jitter, every epoch validated."""
_WHOLE_IMAGE = dict(model="deepvo", glimpses=1, policy="center", first_location="center", rl="none",
                    epochs=100, batch_size=8, lr=1e-4, val_every=5)
"""Identity, glimpse and training of the whole-image baselines (DeepVO, ESP-VO)."""
_QUARTER_INPUT = dict(hidden=256, height=180, width=600)
"""Model: a quarter of the pixels and 256 LSTM units, for CPU budgets."""

PRESETS: dict[str, RamvoConfig] = {
    cfg.name: cfg
    for cfg in (
        _preset("center-1", "observations table: 1 glimpse at the image centre, no RL",
                glimpses=1, policy="center", first_location="center", **_NO_POLICY),
        _preset("random-1", "observations table: 1 glimpse at a random location, no RL",
                glimpses=1, policy="random", **_NO_POLICY),
        _preset("glimpses-4", "observations table: 4 glimpses, policy trained with REINFORCE",
                glimpses=4),
        _preset("glimpses-8",
                "observations table: 8 glimpses, policy trained with REINFORCE (RAM-VO)",
                glimpses=8),
        _preset("glimpses-12", "observations table: 12 glimpses, policy trained with REINFORCE",
                glimpses=12),
        _preset("random-8", "observations table: 8 glimpses at random locations, no RL",
                glimpses=8, policy="random", **_NO_POLICY),
        _preset("spread-8", "observations table: 8 glimpses on a fixed spread layout (jittered in "
                "training), no RL", glimpses=8, policy="spread", first_location="policy", **_NO_POLICY),
        _preset("ppo-256", "PPO table: 8 glimpses, PPO policy, 256 hidden units (2.97M params)",
                hidden=256, **_PPO),
        _preset("ppo-512", "PPO table: 8 glimpses, PPO policy, 512 hidden units (5.92M params)",
                hidden=512, **_PPO),
        _preset("ppo-1024", "PPO table: 8 glimpses, PPO policy, 1024 hidden units (16.54M params)",
                hidden=1024, **_PPO),
        _preset("deepvo", "baseline: DeepVO (FlowNetS encoder + 2 LSTMs of 1000 units) on whole "
                "frames, trained on pairs", hidden=1000, **_WHOLE_IMAGE),
        _preset("deepvo-small", "baseline: DeepVO at 1/4 of the pixels (600x180) with 256 LSTM units, "
                "for CPU budgets", **_WHOLE_IMAGE, **_QUARTER_INPUT),
        _preset("espvo-small", "baseline: ESP-VO-style DeepVO-small with a log-variance head "
                "trained by Gaussian NLL", uncertainty=True, **_WHOLE_IMAGE, **_QUARTER_INPUT),
        _preset("anchored-256", "PPO 256 with an anchored policy that places all 8 glimpses, "
                "2 rollouts a pair (leave-one-out advantage), 14 epochs on CPU",
                hidden=256, **_PPO, **_ANCHORED, rollouts=2, rl_lr=3e-5, rl_start_epoch=4, epochs=14,
                **_CPU_TRAINING),
        _preset("demo", "small and fast: 4 glimpses placed by an anchored policy, H=256, quarter "
                "resolution (300x90), PPO in the last epoch (CPU demo on synthetic data)",
                hidden=256, glimpses=4, height=90, width=300, **_PPO, **_ANCHORED, rl_start_epoch=6,
                epochs=7, batch_size=8, lr=5e-4, rl_lr=1e-5, flip_augment=True, val_every=7, num_workers=0),
    )
}

#: The fields of :class:`RamvoConfig` by what they belong to; every field is in one section.
SECTIONS: dict[str, tuple[str, ...]] = {
    "identity": ("name", "model"),
    "model": ("hidden", "height", "width", "init", "uncertainty"),
    "glimpse": ("glimpses", "patch", "scales", "glimpse_norm"),
    "policy": ("policy", "first_location", "anchored", "road_glimpse", "std_init", "std_min", "std_max"),
    "rl": ("rl", "rl_lr", "rl_start_epoch", "rollouts", "ppo_updates", "ppo_clip", "ppo_memory",
           "entropy_coef"),
    "training": ("epochs", "budget_cpu_s", "batch_size", "lr", "rot_weight", "grad_clip", "weight_decay",
                 "step_loss", "window", "window_loss", "ema", "init_units", "val_every", "seed", "num_workers", "precision"),
    "data": ("flip_augment", "reverse_augment", "photometric_augment", "skip_augment", "skip_rehearsed",
             "static_augment", "rehearse"),
    "prediction": ("predict_rollouts", "predict_seed"),
}


def section_of(field: str) -> str:
    """The section of a config field (see :data:`SECTIONS`)."""
    for section, names in SECTIONS.items():
        if field in names:
            return section
    raise ConfigError(f"unknown config key {field!r}; valid keys: {', '.join(field_names())}")


def preset_names() -> list[str]:
    """Names of the presets, paper experiments first."""
    return list(PRESETS)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``key=value`` override, converting the value to the field's type."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise ConfigError(f"override {text!r} is not of the form key=value (e.g. hidden=256)")
    types = _field_types()
    if key not in types:
        raise ConfigError(f"unknown config key {key!r} in override {text!r}; "
                          f"valid keys: {', '.join(field_names())}")
    expected = types[key]
    try:
        return key, _convert(raw, expected)
    except ValueError:
        raise ConfigError(f"override {key}={raw!r}: expected {_TYPE_HELP[expected]}") from None


_TYPE_HELP: dict[type, str] = {
    int: "an integer (e.g. 8)",
    float: "a number (e.g. 1e-4)",
    bool: "a boolean (true/false, 1/0, yes/no)",
    str: "a string",
}

_BOOLS = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


def _convert(raw: str, expected: type) -> Any:
    if expected is bool:
        if raw.lower() not in _BOOLS:
            raise ValueError(raw)
        return _BOOLS[raw.lower()]
    if expected is int:
        return int(raw)
    if expected is float:
        return float(raw)
    if not raw:
        raise ValueError(raw)
    return raw


def get_config(name: str, overrides: Iterable[str] = ()) -> RamvoConfig:
    """The preset ``name`` with ``key=value`` overrides applied (types checked).

    Raises :class:`ConfigError` for an unknown name or key, or a value of the
    wrong type, listing what is valid.
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown config {name!r}; valid names: {', '.join(PRESETS)}")
    changes = dict(parse_override(text) for text in overrides)
    if not changes:
        return PRESETS[name]
    return PRESETS[name].replace(**changes)


__all__ = [
    "RamvoConfig", "PRESETS", "DESCRIPTIONS", "SECTIONS", "section_of", "get_config", "parse_override", "field_names",
    "preset_names", "MODELS", "POLICIES", "FIRST_LOCATIONS", "RL_ALGORITHMS", "INITS",
]
