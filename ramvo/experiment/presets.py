"""The experiment presets: the tables of the paper, each a list of configurations trained
per seed and of baselines that need no training, with the names of their rows."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from ..errors import ExperimentError

#: Baselines evaluated without training.
BASELINES = ("classical", "constant", "zero")

#: Row names of the paper's tables (Tables II, III and V).
LABELS: dict[str, str] = {
    "center-1": "1 glimpse at center",
    "random-1": "1 glimpse random",
    "glimpses-4": "4 glimpses",
    "glimpses-8": "8 glimpses",
    "random-8": "8 glimpses random",
    "glimpses-12": "12 glimpses",
    "ppo-256": "PPO 256",
    "ppo-512": "PPO 512",
    "ppo-1024": "PPO 1024",
    "deepvo": "DeepVO",
    "deepvo-small": "DeepVO (small)",
    "espvo-small": "ESP-VO (small)",
    "classical": "classical VO (GT scale)",
    "constant": "constant motion",
    "zero": "zero motion",
}


@dataclass(frozen=True)
class ExperimentPreset:
    """One table: configurations trained per seed, then baselines without training."""

    name: str
    title: str
    configs: tuple[str, ...]
    baselines: tuple[str, ...] = ()
    labels: Mapping[str, str] = field(default_factory=dict)
    """Row names that differ from :data:`LABELS` in this table."""
    overrides: tuple[str, ...] = ()
    """``key=value`` config overrides of this table, applied to every config before ``--set``."""
    geometry: tuple[str, ...] = ()
    """Configs whose runs are also predicted by the epipolar engine: rows ``CONFIG+epipolar``
    (the essential matrix's rotation and direction, the run's step lengths) and
    ``CONFIG+ground`` (the same, with the road plane's step lengths, the run's where none)."""
    compute_plot: bool = False
    """Also draw validation error against training CPU time (``compute.png``), with the baselines'
    figures on the same validation sequences as reference lines."""

    def label(self, key: str) -> str:
        base, suffix = split_geometry(key)
        if suffix:
            return f"{self.label(base)} + {GEOMETRY_ROWS[suffix]}"
        return self.labels.get(key, LABELS.get(key, key))

    @property
    def entries(self) -> tuple[str, ...]:
        """Configurations, their epipolar rows, then baselines: the rows of the table, in order."""
        return (*self.configs, *(c + s for s in GEOMETRY_ROWS for c in self.geometry if c in self.configs),
                *self.baselines)


EPIPOLAR = "+epipolar"
"""The suffix of a config's row predicted by the epipolar engine with the run's step lengths."""
GROUND = "+ground"
"""The suffix of a config's row predicted by the epipolar engine with the road plane's step lengths."""
#: The epipolar rows of a config: suffix -> what its label adds.
GEOMETRY_ROWS = {EPIPOLAR: "epipolar geometry", GROUND: "epipolar geometry + ground-plane scale"}


def split_geometry(key: str) -> tuple[str, str]:
    """(config, suffix) of a row's key: ``ppo-256+ground`` -> (``ppo-256``, ``+ground``); the suffix
    is empty for a config's own row."""
    for suffix in GEOMETRY_ROWS:
        if key.endswith(suffix):
            return key[: -len(suffix)], suffix
    return key, ""

BUDGET_CPU_S = 3600
"""Training CPU seconds (all threads) each model gets in the ``budget`` table; ``--set
budget_cpu_s=S`` changes it."""

EXPERIMENTS: dict[str, ExperimentPreset] = {
    p.name: p
    for p in (
        ExperimentPreset(
            "table2", "The number of observations (paper Table II)",
            ("center-1", "random-1", "glimpses-4", "glimpses-8", "random-8", "glimpses-12"),
        ),
        ExperimentPreset(
            "table3", "PPO and the internal state capacity (paper Table III)",
            ("ppo-256", "ppo-512", "ppo-1024"),
        ),
        ExperimentPreset(
            "reinforce-vs-ppo", "REINFORCE against PPO, 8 glimpses and 1024 hidden units",
            ("glimpses-8", "ppo-1024"),
            labels={"glimpses-8": "REINFORCE 1024"},
        ),
        ExperimentPreset(
            "uncertainty", "DeepVO against ESP-VO's uncertainty head (both small, for CPU budgets)",
            ("deepvo-small", "espvo-small"),
        ),
        ExperimentPreset(
            "budget", "RAM-VO's glimpses against random and centred ones and against DeepVO (small) "
            "at equal training CPU time (budget_cpu_s each)",
            ("anchored-256", "random-8", "center-1", "deepvo-small"), BASELINES,
            labels={"anchored-256": "RAM-VO: 8 learned glimpses (anchored-256)"},
            overrides=(f"budget_cpu_s={BUDGET_CPU_S}", "epochs=10000", "val_every=1"),
            compute_plot=True,
        ),
        ExperimentPreset(
            "baselines", "RAM-VO against its baselines (cf. paper Table V)",
            ("ppo-256", "deepvo-small"), BASELINES,
            labels={"ppo-256": "RAM-VO (PPO 256)"}, geometry=("ppo-256",),
        ),
    )
}


def config_override(text: str) -> tuple[str | None, str]:
    """(CONFIG, ``key=value``) of an override ``CONFIG:key=value`` that changes one configuration;
    (None, ``text``) of one that changes every configuration."""
    head, sep, rest = text.partition(":")
    return (head.strip(), rest) if sep and "=" not in head else (None, text)


def get_experiment(name: str) -> ExperimentPreset:
    if name not in EXPERIMENTS:
        raise ExperimentError(f"unknown experiment preset {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


__all__ = ["BASELINES", "LABELS", "EPIPOLAR", "GROUND", "GEOMETRY_ROWS", "split_geometry", "BUDGET_CPU_S", "ExperimentPreset", "EXPERIMENTS", "config_override",
           "get_experiment"]
