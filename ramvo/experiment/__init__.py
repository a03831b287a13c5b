"""The paper's tables as experiments: configs x seeds, trained, predicted, evaluated, tabulated.

An experiment preset (:data:`EXPERIMENTS`) names the configurations of one table
of the paper and the baselines that need no training. :func:`run_experiment`
trains each configuration once per seed, predicts the train and test sequences
of the split with the final checkpoint, evaluates them against the ground truth,
and writes the table::

    DIR/runs/<config>-<config_hash>/   one training per config x seed (seed and epochs
                                       are config fields, so every run has its own hash)
        checkpoints/ history.jsonl tb/ the trainer's run folder
        pred/XX.txt                    trajectory of sequence XX from the final checkpoint
        evaluation.json                metrics per sequence, reused while last.pt is unchanged
    DIR/baselines/<name>/pred/XX.txt, evaluation.json
    DIR/results.csv                    one row per configuration x seed x sequence set
    DIR/results.json                   the rows, the summary, the per-sequence metrics
    DIR/results.md                     the table: mean +- std over seeds, as in the paper

Every step can be interrupted and continued: a finished training (its last
checkpoint has all the epochs) is not repeated, an unfinished one is resumed,
and a sequence already evaluated with the current final checkpoint is not
predicted again.

The modules: :mod:`~ramvo.experiment.presets` (the tables), :mod:`~ramvo.experiment.run`
(training and evaluation), :mod:`~ramvo.experiment.evaluation` (metrics cached beside the
predictions), :mod:`~ramvo.experiment.report` (rows, summary, CSV and Markdown).
"""

from .evaluation import METRICS
from .presets import BASELINES, EXPERIMENTS, LABELS, ExperimentPreset, get_experiment
from .report import format_markdown
from .run import ExperimentOptions, ExperimentResult, default_split, run_experiment

__all__ = [
    "BASELINES",
    "EXPERIMENTS",
    "LABELS",
    "METRICS",
    "ExperimentPreset",
    "ExperimentOptions",
    "ExperimentResult",
    "default_split",
    "get_experiment",
    "run_experiment",
    "format_markdown",
]
