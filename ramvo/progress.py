"""Progress of long work: a tqdm bar on a terminal, short lines in logs and files.

tqdm redraws its bar with carriage returns, which a log file or a CI log keeps
as dozens of fragments on one line. When stderr is not a terminal,
:func:`progress_bar` returns a :class:`LineProgress` instead: one plain line
every 10 % of the work or every 30 s, whichever comes first, and one at the
end.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["LineProgress", "progress_bar"]


class LineProgress:
    """The subset of tqdm's interface ramvo uses (``update``, ``set_postfix``, ``close``, ``with``),
    printed as occasional lines."""

    def __init__(self, total: int | None = None, desc: str = "", unit: str = "it", initial: int = 0,
                 disable: bool = False, file: TextIO | None = None, every_fraction: float = 0.1,
                 every_seconds: float = 30.0) -> None:
        self.total, self.desc, self.unit, self.n = total, desc, unit, int(initial)
        self.disable = disable
        self.file = file
        self.every_fraction, self.every_seconds = every_fraction, every_seconds
        self._postfix = ""
        self._start = self._last_time = time.monotonic()
        self._last_n = self.n
        self._closed = False

    def __enter__(self) -> "LineProgress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def set_postfix(self, **values: Any) -> None:
        self._postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        if self.disable:
            return
        now = time.monotonic()
        step = self.every_fraction * self.total if self.total else None
        if (step and self.n - self._last_n >= step) or now - self._last_time >= self.every_seconds:
            self._print(now)

    def _print(self, now: float) -> None:
        self._last_n, self._last_time = self.n, now
        done = f"{self.n}/{self.total} {self.unit}" if self.total else f"{self.n} {self.unit}"
        pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
        rate = self.n / max(now - self._start, 1e-9)
        extra = f", {self._postfix}" if self._postfix else ""
        out = self.file if self.file is not None else sys.stderr
        print(f"{self.desc}: {done}{pct}, {rate:.1f} {self.unit}/s{extra}", file=out, flush=True)

    def close(self) -> None:
        if not self._closed and not self.disable and self.n != self._last_n:
            self._print(time.monotonic())
        self._closed = True


def progress_bar(total: int | None = None, desc: str = "", unit: str = "it", initial: int = 0,
                 disable: bool = False, leave: bool = True, file: TextIO | None = None) -> Any:
    """A tqdm bar when ``file`` (default stderr) is a terminal, else a :class:`LineProgress`."""
    stream = file if file is not None else sys.stderr
    isatty = getattr(stream, "isatty", None)
    if not disable and callable(isatty) and isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, initial=initial, leave=leave, file=stream,
                    dynamic_ncols=True)
    return LineProgress(total, desc, unit, initial, disable, file)
