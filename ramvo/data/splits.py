"""Named train/validation/test splits of sequences.

* ``paper``: the split of the paper (train 00, 02, 04, 05, 06, 08, 09; validation
  10; test 03, 07): 18,990 training pairs (18,997 frames) of full KITTI.
* ``shared-subset``: the short excerpt of KITTI shipped with the project
  (train 00, 02, 05; validation and test 07).
* ``loo-XX`` (XX one of 00, 02, 05, 07): leave one sequence of the shared
  subset out: train on the other three, validate and test on XX. Recipes are
  chosen by the mean over the four folds, never by one drive.
* ``synthetic``: derived from the folder: every sequence but the
  highest-numbered trains, the highest-numbered validates and tests.
* ``train=A,B,...:val=C[:test=D,...]``: any other, written out (test defaults to the
  validation sequences), e.g. ``train=00,02,04,06,09:val=05`` to train on real and
  synthetic drives of one folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import DataError
from .kitti import list_sequences

__all__ = ["Split", "SPLITS", "get_split", "parse_split"]


@dataclass(frozen=True)
class Split:
    """Sequence names for training, validation and testing."""

    name: str
    train: list[str] = field(default_factory=list)
    val: list[str] = field(default_factory=list)
    test: list[str] = field(default_factory=list)

    @property
    def sequences(self) -> list[str]:
        """Every sequence the split uses, each once, in order of first use."""
        return list(dict.fromkeys([*self.train, *self.val, *self.test]))


SHARED_SUBSET = ("00", "02", "05", "07")
"""The sequences of the KITTI excerpt shipped beside the project."""

#: The presets; None marks a split derived from the dataset folder by :func:`get_split`.
SPLITS: dict[str, Split | None] = {
    "paper": Split("paper", ["00", "02", "04", "05", "06", "08", "09"], ["10"], ["03", "07"]),
    "shared-subset": Split("shared-subset", ["00", "02", "05"], ["07"], ["07"]),
    **{f"loo-{out}": Split(f"loo-{out}", [s for s in SHARED_SUBSET if s != out], [out], [out])
       for out in SHARED_SUBSET},
    "synthetic": None,
}


def _sequence_order(name: str) -> tuple[int, int, str]:
    return (0, int(name), name) if name.isdigit() else (1, 0, name)


def _copy(split: Split) -> Split:
    return Split(split.name, list(split.train), list(split.val), list(split.test))


def parse_split(text: str) -> Split:
    """A split written out as ``train=A,B:val=C[:test=D]`` (test defaults to val)."""
    parts: dict[str, list[str]] = {}
    for part in text.split(":"):
        key, sep, names = part.partition("=")
        key = key.strip()
        seqs = [n.strip() for n in names.split(",") if n.strip()]
        if not sep or key not in ("train", "val", "test") or key in parts or not seqs:
            raise DataError(f"split {text!r}: {part!r} is not one of train=A,B / val=C / test=D "
                            "(e.g. train=00,02,05:val=07)")
        parts[key] = seqs
    if "train" not in parts or "val" not in parts:
        raise DataError(f"split {text!r} needs train=... and val=... (e.g. train=00,02,05:val=07)")
    overlap = sorted(set(parts["train"]) & set(parts["val"] + parts.get("test", [])))
    if overlap:
        raise DataError(f"split {text!r}: sequence(s) {', '.join(overlap)} both train and validate or test")
    return Split(text, parts["train"], parts["val"], parts.get("test", list(parts["val"])))


def get_split(name: str, root: str | Path | None = None) -> Split:
    """The split ``name`` (a preset or one written out, :func:`parse_split`); with ``root``,
    checked against the sequences found there.

    Raises :class:`DataError` for an unknown name or a sequence of the split
    that the dataset folder lacks. ``synthetic`` needs ``root``.
    """
    if "=" in name:
        preset: Split | None = parse_split(name)
    elif name not in SPLITS:
        raise DataError(f"unknown split {name!r}; choose one of {', '.join(SPLITS)}, "
                        "or write one out as train=A,B:val=C")
    else:
        preset = SPLITS[name]
    if root is None:
        if preset is None:
            raise DataError(f"split {name!r} is derived from a dataset folder; give its root")
        return _copy(preset)
    available = list_sequences(root)
    if preset is None:
        ordered = sorted(available, key=_sequence_order)
        if len(ordered) < 2:
            raise DataError(
                f"split {name!r} needs at least 2 sequences in {Path(root) / 'sequences'}, found {len(ordered)}"
            )
        return Split(name, ordered[:-1], [ordered[-1]], [ordered[-1]])
    missing = [s for s in preset.sequences if s not in available]
    if missing:
        raise DataError(
            f"split {name!r} needs sequence(s) {', '.join(missing)}, missing in {Path(root) / 'sequences'} "
            f"(found: {', '.join(available) or 'none'}); choose another split or add them"
        )
    return _copy(preset)
