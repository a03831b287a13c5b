"""A resumable on-disk cache of preprocessed frames, one memory-mapped array per sequence.

Layout, under the cache folder (``--cache``, else ``$RAMVO_CACHE``, else
``$XDG_CACHE_HOME/ramvo``, else ``~/.cache/ramvo``)::

    <cache>/<hash of the absolute dataset root>/
      dataset.json                 which dataset root this folder is for
      XX/frames.npy                uint8 [N, 360, 1200], read with np.load(mmap_mode="r")
      XX/manifest.json             format version, settings, frame count, shape,
                                   source frames (name, size, mtime) and calib/poses/times
      XX.600x180-1a2b3c/           the same sequence preprocessed with other settings
                                   (size and a hash of the settings; the default
                                   1200x360 settings use the plain name XX)
      .XX.partial/                 a build in progress (frames.npy + progress.json)
      .XX.lock                     held while a process builds XX

The cache never lives inside the dataset folder, which may be read-only.

A build writes into ``.XX.partial`` and renames it to ``XX`` only when every
frame is written, so an interrupted build never leaves a cache that looks
complete. Frames are processed in chunks by a pool of threads (decoding, resizing
and CLAHE release Python's GIL, and threads leave no process behind when the
command is killed, nor re-run a script without a main guard); each writes
its chunk straight into the partial memmap, and ``progress.json`` records the
chunks that are done together with a fingerprint (name, size, mtime) of their
source frames. A later build resumes: it keeps the finished chunks whose
sources did not change and processes the rest.

A cache is valid while its format version, preprocessing settings and source
frames (names, sizes, modification times) match; otherwise it is rebuilt.
Poses, calibration and timestamps are always read from the dataset (they are
not part of the cached array); the manifest records their fingerprints for
provenance.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..errors import CacheError, DataError, RamvoError
from ..fileio import check_output_dir, read_json, write_json
from ..progress import progress_bar
from .kitti import KittiSequence, read_sequence
from .preprocess import PreprocessSettings, load_gray, preprocess

logger = logging.getLogger(__name__)

__all__ = [
    "FORMAT_VERSION",
    "CHUNK_SIZE",
    "CachedSequence",
    "default_cache_dir",
    "dataset_cache_dir",
    "cache_folder_name",
    "build_cache",
    "CacheBuilder",
    "open_cache",
]

#: Bumped whenever the cached array or manifest changes meaning.
FORMAT_VERSION = 1
#: Frames per work unit (and per resume step).
CHUNK_SIZE = 32

_FRAMES = "frames.npy"
_MANIFEST = "manifest.json"
_PROGRESS = "progress.json"


@dataclass
class CachedSequence:
    """A sequence whose preprocessed frames are memory-mapped from the cache.

    Attributes:
        name: sequence name.
        frames: ``uint8 [N, H, W]`` read-only memmap (``[N, 360, 1200]`` by default);
            index it (``frames[t]``) to read single frames, never copy it whole.
        poses: ``[N, 4, 4]`` camera-to-world ground truth, or None.
        P0: ``[3, 4]`` projection matrix of the source frames (source pixel units).
        times: ``[N]`` timestamps in seconds.
        source: the sequence folder ``ROOT/sequences/<name>``.
        source_size: ``(width, height)`` of the source frames.
        path: the cache folder of this sequence (None for frames held in memory).
        status: ``"built"``, ``"resumed"`` (finished a previous partial build) or
            ``"reused"`` when it comes from the cache; ``""`` otherwise.
    """

    name: str
    frames: np.ndarray
    poses: np.ndarray | None
    P0: np.ndarray
    times: np.ndarray
    source: Path
    source_size: tuple[int, int] = (0, 0)
    path: Path | None = None
    status: str = ""

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    @property
    def nbytes(self) -> int:
        """Size of the cached frames on disk, in bytes."""
        return int(self.frames.nbytes)

    def principal_point_x(self) -> float:
        """Horizontal principal point ``cx`` in cached-frame pixels (pixel centres at integers).

        The resize maps source column ``u`` to ``(u + 0.5) * W / W_src - 0.5``.
        """
        if self.source_size[0] <= 0:
            raise DataError(f"sequence {self.name}: the source frame size is unknown, cx cannot be scaled")
        scale = self.frames.shape[2] / self.source_size[0]
        return (float(self.P0[0, 2]) + 0.5) * scale - 0.5

    def __getstate__(self) -> dict[str, Any]:
        # A memmap is pickled (e.g. into DataLoader workers) as its path, never its contents.
        state = self.__dict__.copy()
        if isinstance(self.frames, np.memmap) and self.frames.filename:
            state["frames"] = ("memmap", str(self.frames.filename))
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        frames = state["frames"]
        if isinstance(frames, tuple) and frames[:1] == ("memmap",):
            state["frames"] = np.load(frames[1], mmap_mode="r")
        self.__dict__.update(state)


# ---------------------------------------------------------------- locations


def default_cache_dir() -> Path:
    """``$RAMVO_CACHE``, else ``$XDG_CACHE_HOME/ramvo``, else ``~/.cache/ramvo``."""
    if os.environ.get("RAMVO_CACHE"):
        return Path(os.environ["RAMVO_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "ramvo"
    return Path.home() / ".cache" / "ramvo"


def dataset_cache_dir(root: str | Path, cache_dir: str | Path | None = None) -> Path:
    """The cache subfolder for the dataset at ``root`` (keyed by a hash of its absolute path)."""
    base = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    key = hashlib.sha256(str(Path(root).expanduser().resolve()).encode("utf-8")).hexdigest()[:16]
    return base.absolute() / key


# ---------------------------------------------------------------- fingerprints


def _stat(path: Path) -> list[Any]:
    """``[name, size, mtime_ns]`` of a file."""
    try:
        st = path.stat()
    except OSError as exc:
        raise DataError(f"cannot read {path}: {exc.strerror or exc}") from None
    return [path.name, int(st.st_size), int(st.st_mtime_ns)]


def _optional_stat(path: Path) -> list[Any] | None:
    return _stat(path) if path.is_file() else None


def _chunk_bounds(n: int) -> list[tuple[int, int]]:
    return [(s, min(s + CHUNK_SIZE, n)) for s in range(0, n, CHUNK_SIZE)]


def _chunk_key(stats: list[list[Any]]) -> str:
    return hashlib.sha256(json.dumps(stats).encode("utf-8")).hexdigest()[:20]


def _write_json(path: Path, data: dict[str, Any]) -> None:
    try:
        write_json(path, data, indent=1)
    except RamvoError as exc:
        raise CacheError(str(exc)) from None


# ---------------------------------------------------------------- validation


def _open_valid(
    seq: KittiSequence, folder: Path, settings: PreprocessSettings, frame_stats: list[list[Any]], status: str
) -> CachedSequence | str:
    """The cache in ``folder`` if it serves these sources and settings, else why not."""
    manifest = read_json(folder / _MANIFEST)
    if manifest is None:
        return "no cache" if not folder.exists() else "manifest missing or unreadable"
    if manifest.get("format_version") != FORMAT_VERSION:
        return f"cache format {manifest.get('format_version')} (this version writes {FORMAT_VERSION})"
    if manifest.get("settings") != settings.to_dict():
        return "preprocessing settings changed"
    cached = manifest.get("sources", {}).get("frames")
    if cached != frame_stats:
        if not isinstance(cached, list) or len(cached) != len(frame_stats):
            return "number of source frames changed"
        first = next(i for i, (a, b) in enumerate(zip(cached, frame_stats)) if a != b)
        return f"source frame {frame_stats[first][0]} changed"
    try:
        frames = np.load(folder / _FRAMES, mmap_mode="r")
    except (OSError, ValueError):
        return "frames.npy missing or unreadable"
    if frames.dtype != np.uint8 or frames.shape != (len(frame_stats), *settings.shape):
        return f"frames.npy has shape {list(frames.shape)}"
    size = manifest.get("source_size") or [0, 0]
    return CachedSequence(
        name=seq.name,
        frames=frames,
        poses=seq.poses,
        P0=seq.P0,
        times=seq.times,
        source=seq.folder,
        source_size=(int(size[0]), int(size[1])),
        path=folder,
        status=status,
    )


def cache_folder_name(name: str, settings: PreprocessSettings) -> str:
    """Folder of sequence ``name`` under the dataset's cache folder for ``settings``.

    ``XX`` for the default settings, ``XX.<W>x<H>-<hash>`` for any other, so
    caches at several resolutions (RAM-VO at 1200x360, DeepVO-small at 600x180)
    live side by side instead of rebuilding each other.
    """
    if settings == PreprocessSettings():
        return name
    digest = hashlib.sha1(json.dumps(settings.to_dict(), sort_keys=True).encode("utf-8")).hexdigest()[:6]
    return f"{name}.{settings.width}x{settings.height}-{digest}"


def open_cache(
    root: str | Path,
    name: str,
    cache_dir: str | Path | None = None,
    settings: PreprocessSettings = PreprocessSettings(),
) -> CachedSequence:
    """Open the valid cache of sequence ``name``; :class:`CacheError` if it is missing or stale."""
    seq = read_sequence(root, name)
    folder = dataset_cache_dir(seq.root, cache_dir) / cache_folder_name(name, settings)
    cached = _open_valid(seq, folder, settings, [_stat(p) for p in seq.frames], "reused")
    if isinstance(cached, str):
        if settings == PreprocessSettings():
            how = (f"run: ramvo prepare --data {seq.root} --sequences {name}"
                   + (f" --cache {cache_dir}" if cache_dir is not None else ""))
        else:  # ramvo prepare builds the default 1200x360 settings only
            how = (f"build it at {settings.width}x{settings.height} with "
                   "ramvo.data.cache.build_cache(..., settings=...) (ramvo train does so itself)")
        raise CacheError(f"no valid cache of sequence {name} in {folder} ({cached}); {how}")
    return cached


# ---------------------------------------------------------------- building


def _process_chunk(
    frames_path: str, index: int, start: int, paths: list[str], settings: PreprocessSettings
) -> tuple[int, list[tuple[int, int]]]:
    """Preprocess ``paths`` into rows ``start...`` of the memmap; return ``(index, [(w, h)...])``."""
    out = np.load(frames_path, mmap_mode="r+")
    sizes: list[tuple[int, int]] = []
    try:
        for i, p in enumerate(paths):
            gray = load_gray(p)
            sizes.append((int(gray.shape[1]), int(gray.shape[0])))  # one per frame, in order
            out[start + i] = preprocess(gray, settings)
        out.flush()
    finally:
        del out
    return index, sizes


@contextlib.contextmanager
def _lock(path: Path) -> Iterator[None]:
    """Exclusive advisory lock on ``path`` (waits for another builder of the same sequence)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            logger.info("waiting for another process that builds %s", path.name)
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _prepare_partial(
    partial: Path, settings: PreprocessSettings, n: int, chunk_keys: list[str]
) -> tuple[dict[str, Any], set[int]]:
    """Open or start the partial build; return ``(progress, indices of chunks to do)``."""
    plan = {"format_version": FORMAT_VERSION, "settings": settings.to_dict(), "frame_count": n,
            "chunk_size": CHUNK_SIZE}
    progress = read_json(partial / _PROGRESS)
    frames_ok = False
    if progress is not None and progress.get("plan") == plan:
        try:
            arr = np.load(partial / _FRAMES, mmap_mode="r")
            frames_ok = arr.dtype == np.uint8 and arr.shape == (n, *settings.shape)
            del arr
        except (OSError, ValueError):
            frames_ok = False
    if not frames_ok:
        if partial.exists():
            shutil.rmtree(partial)
        partial.mkdir(parents=True)
        arr = np.lib.format.open_memmap(partial / _FRAMES, mode="w+", dtype=np.uint8, shape=(n, *settings.shape))
        del arr
        progress = {"plan": plan, "done": {}, "sizes": {}}
        _write_json(partial / _PROGRESS, progress)
    assert progress is not None
    done = {int(k): v for k, v in progress.get("done", {}).items()}
    keep = {i for i, key in done.items() if i < len(chunk_keys) and chunk_keys[i] == key}
    progress["done"] = {str(i): chunk_keys[i] for i in sorted(keep)}
    progress["sizes"] = {k: v for k, v in progress.get("sizes", {}).items() if int(k) in keep}
    todo = set(range(len(chunk_keys))) - keep
    return progress, todo


def _check_space(folder: Path, nbytes: int) -> None:
    free = shutil.disk_usage(folder).free
    if free < nbytes:
        raise CacheError(
            f"not enough disk space in {folder}: the cache needs {nbytes / 1e9:.2f} GB, "
            f"{free / 1e9:.2f} GB are free; free some space or choose another --cache folder"
        )


class CacheBuilder:
    """Builds the caches of sequences of one dataset, sharing one pool of worker threads.

    The pool starts only when a sequence needs building, so validating
    up-to-date caches stays instant. Use as a context manager::

        with CacheBuilder(root, workers=2) as builder:
            for name in names:
                cached = builder.build(name)

    ``workers``: threads that preprocess frames (with ``workers=1`` they are processed in the
    calling thread).
    """

    def __init__(
        self,
        root: str | Path,
        cache_dir: str | Path | None = None,
        settings: PreprocessSettings = PreprocessSettings(),
        workers: int = 2,
        progress: bool = True,
    ) -> None:
        self.root = root
        self.cache_dir = cache_dir
        self.settings = settings
        self.workers = max(1, int(workers))
        self.progress = progress
        self._pool: ThreadPoolExecutor | None = None

    def __enter__(self) -> "CacheBuilder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker pool (if it was started)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def build(self, name: str) -> CachedSequence:
        """Reuse, finish or build the cache of sequence ``name`` (see :func:`build_cache`)."""
        settings = self.settings
        seq = read_sequence(self.root, name)
        base = self._base(seq)
        key = cache_folder_name(name, settings)
        folder = base / key
        frame_stats = [_stat(p) for p in seq.frames]
        with _lock(base / f".{key}.lock"):
            cached = _open_valid(seq, folder, settings, frame_stats, "reused")
            if not isinstance(cached, str):
                logger.debug("cache of %s is valid: %s", name, folder)
                return cached
            if folder.exists():
                logger.info("rebuilding the cache of sequence %s: %s", name, cached)

            n = len(seq)
            bounds = _chunk_bounds(n)
            keys = [_chunk_key(frame_stats[s:e]) for s, e in bounds]
            partial = base / f".{key}.partial"
            _check_space(base, n * settings.height * settings.width)
            state, todo = _prepare_partial(partial, settings, n, keys)
            already = sum(e - s for i, (s, e) in enumerate(bounds) if i not in todo)
            if already:
                logger.info("sequence %s: resuming a previous build, %d of %d frames already done", name, already, n)
            frames_path = str(partial / _FRAMES)
            jobs = [
                (frames_path, i, bounds[i][0], [str(p) for p in seq.frames[slice(*bounds[i])]], settings)
                for i in sorted(todo)
            ]


            with progress_bar(total=n, initial=already, unit="frame", desc=f"sequence {name}",
                              disable=not self.progress) as bar:

                def on_done(index: int, sizes: list[tuple[int, int]]) -> None:
                    state["done"][str(index)] = keys[index]
                    # each distinct (width, height) of the chunk with the offset of its first frame
                    firsts: dict[tuple[int, int], int] = {}
                    for offset, size in enumerate(sizes):
                        firsts.setdefault(size, offset)
                    state["sizes"][str(index)] = [[w, h, i] for (w, h), i in sorted(firsts.items())]
                    _write_json(partial / _PROGRESS, state)
                    bar.update(len(sizes))

                self._run(jobs, on_done)

            manifest = {
                "format_version": FORMAT_VERSION,
                "sequence": name,
                "dataset_root": str(seq.root),
                "settings": settings.to_dict(),
                "frame_count": n,
                "shape": [n, *settings.shape],
                "dtype": "uint8",
                "source_size": list(_single_size(seq, state["sizes"], bounds)),
                "sources": {
                    "frames": frame_stats,
                    "calib": _optional_stat(seq.calib_path),
                    "times": _optional_stat(seq.times_path),
                    "poses": _optional_stat(seq.poses_path),
                },
            }
            (partial / _PROGRESS).unlink()
            _write_json(partial / _MANIFEST, manifest)
            _publish(partial, folder)
            logger.debug("cached sequence %s: %d frames in %s", name, n, folder)
            built = _open_valid(seq, folder, settings, frame_stats, "resumed" if already else "built")
            if isinstance(built, str):
                raise CacheError(f"the cache just written in {folder} does not read back ({built})")
            return built

    def _base(self, seq: KittiSequence) -> Path:
        """The dataset's cache folder, created and checked to be writable and outside the dataset."""
        base = dataset_cache_dir(seq.root, self.cache_dir)
        if base.resolve().is_relative_to(seq.root.resolve()):
            raise CacheError(
                f"cache folder {base} is inside the dataset folder {seq.root}; choose a cache folder outside it"
            )
        try:
            check_output_dir(base, "cache folder")
        except RamvoError as exc:
            raise CacheError(f"{exc}; set --cache or RAMVO_CACHE to a writable folder") from None
        if not (base / "dataset.json").exists():
            _write_json(base / "dataset.json", {"root": str(seq.root.resolve())})
        return base

    def _run(self, jobs: list[tuple[Any, ...]], on_done: Callable[[int, list[tuple[int, int]]], None]) -> None:
        """Run ``_process_chunk(*job)`` for every job; ``on_done(index, sizes)`` as each finishes.

        On an error the queued chunks are cancelled, the running ones
        finish (and are recorded), and the error is raised.
        """
        if self.workers == 1:
            for job in jobs:
                on_done(*_process_chunk(*job))
            return
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="ramvo-cache")
        queue = list(jobs)
        pending: set[Future[tuple[int, list[tuple[int, int]]]]] = set()
        try:
            while queue or pending:
                while queue and len(pending) < 2 * self.workers:
                    pending.add(self._pool.submit(_process_chunk, *queue.pop(0)))
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    on_done(*fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            wait(pending)
            for fut in pending:  # keep what finished meanwhile, for the next run
                if not fut.cancelled() and fut.exception() is None:
                    on_done(*fut.result())
            raise


def build_cache(
    root: str | Path,
    name: str,
    cache_dir: str | Path | None = None,
    settings: PreprocessSettings = PreprocessSettings(),
    workers: int = 2,
    progress: bool = True,
) -> CachedSequence:
    """Build (or reuse, or finish) the cache of sequence ``name`` of the dataset at ``root``.

    Returns the opened :class:`CachedSequence`, whose ``status`` says whether
    it was ``"reused"``, ``"built"`` or ``"resumed"`` (a previous interrupted
    build was finished). Raises :class:`DataError` naming a frame that cannot
    be decoded (the finished chunks are kept for the next run; no final cache
    is written) and :class:`CacheError` for an unusable cache folder.
    """
    with CacheBuilder(root, cache_dir, settings, workers, progress) as builder:
        return builder.build(name)


def _single_size(seq: KittiSequence, sizes: dict[str, Any], bounds: list[tuple[int, int]]) -> tuple[int, int]:
    """The one source frame size of the sequence; DataError if the frames differ in size."""
    seen: dict[tuple[int, int], int] = {}
    for k, chunk_sizes in sorted(sizes.items(), key=lambda kv: int(kv[0])):
        for s in chunk_sizes:  # [w, h, offset of its first frame in the chunk] ([w, h] before)
            offset = int(s[2]) if len(s) > 2 else 0
            seen.setdefault((int(s[0]), int(s[1])), bounds[int(k)][0] + offset)
    if len(seen) != 1:
        listing = "; ".join(f"{w}x{h} from {seq.frames[i].name}"
                            for (w, h), i in sorted(seen.items(), key=lambda kv: kv[1]))
        raise DataError(
            f"frames of sequence {seq.name} in {seq.folder / 'image_0'} differ in size ({listing}); "
            "one sequence must come from one camera"
        )
    return next(iter(seen))


def _publish(partial: Path, folder: Path) -> None:
    """Rename the finished ``partial`` folder to ``folder``, replacing a stale cache."""
    stale = folder.with_name(f".{folder.name}.stale")
    if stale.exists():
        shutil.rmtree(stale)
    if folder.exists():
        os.replace(folder, stale)
    os.replace(partial, folder)
    if stale.exists():
        shutil.rmtree(stale, ignore_errors=True)
