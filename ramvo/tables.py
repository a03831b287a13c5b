"""Numbers and tables as ramvo prints them: one format for each, shared by every command.

Standard library only, so a command's ``--help`` and its text output stay cheap.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

MISSING = "-"
"""What a table shows where a value is missing or not a finite number."""


def finite(value: Any) -> Any:
    """``value`` as it is, except a float that is NaN or infinite, which becomes None
    (what JSON can hold, and what a table shows as missing)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def format_number(value: float | int | None, spec: str, missing: str = MISSING) -> str:
    """``format(value, spec)``, or ``missing`` for None and for a NaN or infinite float."""
    if finite(value) is None:
        return missing
    return format(value, spec)


def format_percent(fraction: float | None, spec: str) -> str:
    """A fraction as a percentage, ``format(100 * fraction, spec)`` (``-`` when there is none)."""
    return format_number(100 * fraction if fraction is not None else None, spec)


def format_params(n: int | None) -> str:
    """A parameter count: ``2.97M``, ``12.3k``, ``512`` (``-`` when there is none)."""
    if n is None:
        return MISSING
    if n >= 1_000_000:
        return f"{n / 1e6:.2f}M"
    if n >= 1_000:
        return f"{n / 1e3:.1f}k"
    return str(n)


def plural(n: int, word: str) -> str:
    """``1 seed``, ``3 seeds``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """Columns padded to their widest cell, the first ``left`` aligned left and the rest
    right, a rule under the header; no trailing spaces."""
    table = [list(header), *map(list, rows)]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        padded = [c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths))]
        return "  ".join(padded).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(table[0]), rule, *map(line, table[1:])])


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> list[str]:
    """The lines of a Markdown table, the first ``left`` columns aligned left and the rest right."""
    align = "|" + "|".join(":---" if i < left else "---:" for i in range(len(header))) + "|"
    return ["| " + " | ".join(header) + " |", align, *("| " + " | ".join(r) + " |" for r in rows)]


__all__ = ["MISSING", "finite", "format_number", "format_percent", "format_params", "plural", "text_table", "markdown_table"]
