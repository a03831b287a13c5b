"""The public API resolves, and the CLI's --help imports no heavy module."""

import subprocess
import sys

import ramvo


def test_every_public_name_resolves():
    for name in ramvo.__all__:
        assert getattr(ramvo, name) is not None, name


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
