"""Atomic file writing and output-path checks shared by every writer.

Every file ramvo writes goes to a temporary name in the destination folder and
is renamed over the target only once complete, so an interrupted process leaves
either the old file or the new one, never a half-written one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator, Mapping

from .errors import RamvoError

_EXAMPLES = (("figure", "figure.png"), ("gif", "pairs.gif"), ("onnx", "model.onnx"),
             ("glimpse", "glimpses.csv"), ("uncertainty", "sigma.csv"))
"""An example file name for each kind of output, for the error that got a folder."""


def check_output_path(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Fail early (before any work) if ``path`` cannot be written.

    The parent folder must exist and be writable (a file is created there and
    removed again: permission bits do not stop root, and some folders, like
    /proc, refuse new files whatever their bits say); ``path`` must not be a folder.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        example = next((name for word, name in _EXAMPLES if word in what.lower()), "out.txt")
        raise RamvoError(f"{what} {p} is a folder; give a file name such as {p / example}")
    if parent.exists() and not parent.is_dir():
        raise RamvoError(f"cannot write {what} {p}: {parent} is a file, not a folder")
    if not parent.is_dir():
        raise RamvoError(f"cannot write {what} {p}: folder {parent} does not exist (create it first)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RamvoError(f"cannot write {what} {p}: folder {parent} is not writable")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise RamvoError(f"cannot write {what} {p}: folder {parent} takes no new file "
                         f"({exc.strerror or exc}); choose another folder") from None
    os.close(fd)
    os.unlink(probe)
    return p


def check_distinct(outputs: Mapping[str, str | os.PathLike[str] | None],
                   inputs: Mapping[str, str | os.PathLike[str] | Iterable[str | os.PathLike[str]] | None]
                   ) -> None:
    """Fail if an output path names one of the inputs or another output.

    ``outputs`` maps each output's description to its path (None: not asked
    for); ``inputs`` maps each input's description to a path or to the paths
    of its files (an image folder's frames). Paths are compared resolved, so
    ``./a.txt`` and ``a.txt`` are the same file.
    """
    def key(path: str | os.PathLike[str]) -> Path:
        return Path(path).expanduser().resolve()

    seen: dict[Path, str] = {}
    for what, paths in inputs.items():
        if paths is None:
            continue
        for path in [paths] if isinstance(paths, (str, os.PathLike)) else paths:
            seen.setdefault(key(path), what)
    for what, path in outputs.items():
        if path is None:
            continue
        other = seen.get(key(path))
        if other is not None:
            raise RamvoError(f"{what} {path} is also the {other}; writing it would destroy that file "
                             "(choose another output path)")
        seen[key(path)] = what


def check_output_dir(path: str | os.PathLike[str], what: str = "output folder", create: bool = True) -> Path:
    """Create ``path`` (and parents) if needed and check it is a writable folder.

    With ``create=False`` nothing is created: it only checks that ``path`` is a
    writable folder or could be created (its nearest existing ancestor is a
    writable folder), so a command can fail before any work without leaving
    an empty folder behind.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise RamvoError(f"{what} {p} exists and is not a folder; choose another path")
    if not create:
        ancestor = p if p.exists() else next((a for a in p.absolute().parents if a.exists()), Path("/"))
        if not ancestor.is_dir():
            raise RamvoError(f"cannot create {what} {p}: {ancestor} is a file, not a folder")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise RamvoError(f"cannot create {what} {p}: folder {ancestor} is not writable")
        return p
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RamvoError(f"cannot create {what} {p}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise RamvoError(f"{what} {p} is not writable")
    return p


_UMASK: list[int] = []


def _umask() -> int:
    """The process umask (read once; os.umask can only be read by setting it)."""
    if not _UMASK:
        mask = os.umask(0o022)
        os.umask(mask)
        _UMASK.append(mask)
    return _UMASK[0]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched.
    A full disk (``OSError``) is reported as a :class:`RamvoError` that says the
    previous file was kept.
    """
    target = Path(path)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    except OSError as exc:
        raise RamvoError(f"could not write {target}: {exc.strerror or exc} (in folder {target.parent}); "
                         "the previous file (if any) was kept") from None
    try:  # mkstemp makes the file private (0600); give it the mode an ordinary open() would
        os.fchmod(fd, 0o666 & ~_umask())
    except (AttributeError, OSError):  # pragma: no cover - not POSIX
        pass
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise RamvoError(
            f"could not write {target}: {exc.strerror or exc}; the previous file (if any) was kept"
        ) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs: object) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; rename on success."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:  # type: ignore[call-overload]
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def read_json(path: str | os.PathLike[str]) -> dict | None:
    """The JSON object stored at ``path``, or None if it is missing, unreadable or not an object."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_json(path: str | os.PathLike[str], data: object, indent: int = 2) -> None:
    """Write ``data`` as JSON atomically (NaN and infinities refused)."""
    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=indent, allow_nan=False)
        fh.write("\n")
