"""Work ahead of the model: an iterator run in a background thread.

Decoding (``cv2.imdecode``, a video's ``read``), CLAHE, resizing and KLT tracking release
Python's GIL, so a thread that prepares the next frames overlaps them with the forward
pass of the current ones. :func:`prefetch` runs ``fn(item)`` for each item of an iterable
in one thread, ``depth`` items ahead, in order; an exception in the thread is raised in
the consumer at the item where it happened, and the thread stops when the consumer stops
(a closed or garbage-collected generator, an exception): nothing outlives the call.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar("T")
U = TypeVar("U")

__all__ = ["prefetch"]

_DONE = object()


def prefetch(items: Iterable[T], fn: Callable[[T], U], depth: int = 8) -> Iterator[U]:
    """``fn(item)`` for each of ``items``, computed in a background thread up to ``depth`` ahead.

    ``depth=0`` computes in the caller's thread (no thread at all).
    """
    if depth <= 0:
        for item in items:
            yield fn(item)
        return
    out: queue.Queue[object] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(value: object) -> bool:
        while not stop.is_set():
            try:
                out.put(value, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for item in items:
                if stop.is_set() or not put(("ok", fn(item))):
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            put(("error", exc))
            return
        put(_DONE)

    thread = threading.Thread(target=work, name="ramvo-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            got = out.get()
            if got is _DONE:
                return
            kind, value = got  # type: ignore[misc]
            if kind == "error":
                raise value  # type: ignore[misc]
            yield value  # type: ignore[misc]
    finally:
        stop.set()
        thread.join()
