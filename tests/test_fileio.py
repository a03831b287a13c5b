"""Output-path checks and atomic writes (ramvo.fileio)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ramvo.errors import RamvoError
from ramvo.fileio import atomic_open, atomic_path, check_distinct, check_output_path


def test_output_checks_refuse_folders_that_take_no_file_and_outputs_that_are_inputs(tmp_path):
    if Path("/proc/self").is_dir():  # permission bits do not stop root; /proc refuses new files
        with pytest.raises(RamvoError, match="takes no new file"):
            check_output_path("/proc/ramvo-out.txt")
        with pytest.raises(RamvoError, match="could not write /proc/ramvo-out.txt"):
            with atomic_path("/proc/ramvo-out.txt"):
                pass
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    check_distinct({"trajectory": a, "glimpse file": None}, {"checkpoint": b, "input frame": [tmp_path / "c.png"]})
    with pytest.raises(RamvoError, match="trajectory .*a.txt is also the checkpoint"):
        check_distinct({"trajectory": a}, {"checkpoint": tmp_path / "." / "a.txt"})
    with pytest.raises(RamvoError, match="glimpse file .* is also the trajectory"):
        check_distinct({"trajectory": a, "glimpse file": a}, {})
    assert not list(tmp_path.iterdir())  # the checks write nothing


def test_atomic_open_leaves_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "t.txt"
    target.write_text("old\n")
    with pytest.raises(ValueError):
        with atomic_open(target) as fh:
            fh.write("half")
            raise ValueError("interrupted")
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["t.txt"]


def test_progress_in_a_log_is_a_few_lines():
    """Off a terminal, progress is one line every 10 % (not a carriage-return bar)."""
    import io

    from ramvo.progress import LineProgress, progress_bar

    out = io.StringIO()
    bar = progress_bar(total=160, desc="predict", unit="frame", file=out)
    assert isinstance(bar, LineProgress)
    with bar:
        for _ in range(160):
            bar.update(1)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and 9 <= len(lines) <= 11
    assert lines[-1].startswith("predict: 160/160 frame (100 %)")
    quiet = io.StringIO()
    with progress_bar(total=10, file=quiet, disable=True) as bar:
        bar.update(10)
    assert quiet.getvalue() == ""
