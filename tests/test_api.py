"""The public API resolves, and the CLI's --help imports no heavy module."""

import importlib
import subprocess
import sys
from importlib.metadata import version

import pytest

import ramvo


def test_version_dir_and_unknown_names():
    assert "__version__" in ramvo.__all__ and ramvo.__version__ == version("ramvo")
    assert sorted(dir(ramvo)) == sorted(ramvo.__all__)
    with pytest.raises(AttributeError, match="no attribute 'Ramvo'"):
        ramvo.Ramvo  # noqa: B018 - the attribute access is the test


@pytest.mark.parametrize("name", [n for n in ramvo.__all__ if n != "__version__"])
def test_every_public_name_resolves(name: str):
    """Each name is the function or class of that name, also once its module is loaded (as after any use)."""
    importlib.import_module(ramvo._EXPORTS[name])
    obj = getattr(ramvo, name)
    assert callable(obj) and obj.__name__ == name, (name, obj)


def test_training_api_is_the_train_package():
    """``ramvo.train`` is the training package (a subpackage cannot also be a function of
    ``ramvo``): its ``train`` and ``TrainOptions`` are the trainer's."""
    from ramvo.train import TrainOptions, train
    from ramvo.train.trainer import TrainOptions as Options, train as train_fn

    assert train is train_fn and TrainOptions is Options and "train" not in ramvo.__all__


def test_help_lists_every_command_without_importing_torch():
    code = (
        "import sys; from ramvo.cli import build_parser, COMMANDS; p = build_parser(); "
        "h = p.format_help(); missing = [c for c in COMMANDS if c not in h]; "
        "heavy = [m for m in ('torch', 'cv2', 'matplotlib', 'scipy') if m in sys.modules]; "
        "print(missing, heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[] []"


def test_every_flag_of_every_command_has_help():
    """`ramvo COMMAND --help` explains each option (argparse prints a bare flag otherwise)."""
    import argparse

    from ramvo.cli import build_parser

    missing = []

    def walk(parser: argparse.ArgumentParser, path: str) -> None:
        for action in parser._actions:  # noqa: SLF001 - argparse has no public listing
            if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")
            elif action.option_strings and action.help in (None, "") and action.dest != "help":
                missing.append(f"{path} {'/'.join(action.option_strings)}")

    walk(build_parser(), "ramvo")
    assert not missing, "flags without help: " + ", ".join(missing)


def test_experiment_help_lists_every_preset():
    from ramvo.cli.experiment import PRESETS_HELP
    from ramvo.experiment.presets import EXPERIMENTS

    assert sorted(PRESETS_HELP) == sorted([*EXPERIMENTS, "loo", "pretrain", "bundled"])
