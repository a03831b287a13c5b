"""The documented library calls work from a plain script with no ``__main__`` guard."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _script(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    script = tmp_path / "quick.py"
    script.write_text(body)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)


def test_build_cache_from_a_guardless_script_says_what_to_do(tiny_data: Path, tmp_path: Path):
    """No hang: the workers re-import the script, and the call that it makes again there stops
    with the reason, which the script's own call reports; workers=1 needs no guard."""
    call = (f"build_cache({str(tiny_data)!r}, '01', cache_dir={str(tmp_path / 'cache')!r}, "
            "workers={}, progress=False)")
    proc = _script(tmp_path, "from ramvo.data.cache import build_cache\n" + call.format(2) + "\n")
    assert proc.returncode != 0
    assert "__main__" in proc.stderr.splitlines()[-1]
    proc = _script(tmp_path, "from ramvo.data.cache import build_cache\n"
                   f"print('frames', len({call.format(1)}))\n")
    assert proc.returncode == 0, proc.stderr
    assert "frames 12" in proc.stdout


def test_synthesize_from_a_guardless_script_says_what_to_do(tmp_path: Path):
    proc = _script(tmp_path, (
        "from ramvo.synth import synthesize\n"
        f"synthesize({str(tmp_path / 'data')!r}, ['00'], 4, seed=1, workers=2, progress=False)\n"))
    assert proc.returncode != 0
    assert "__main__" in proc.stderr.splitlines()[-1]
