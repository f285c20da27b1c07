"""Read ahead: the next items of an iterator made in a thread while the caller works.

``Prefetch(chunks, depth)`` is an iterator over the same items in the same order; a
daemon thread pulls them from ``chunks`` into a queue of at most ``depth`` items.
The table reader's parser (compiled, ``nogil``) then parses the next block while
the filters (compiled, ``nogil`` too) run on this one, so the two use both cores.
An exception raised by ``chunks`` (a ``DataError`` naming a bad line) is raised
by ``next()`` after the items before it, as without the thread. ``close()``
stops the thread (the caller's error path); leaving it is harmless too (daemon).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from typing import Generic, TypeVar

T = TypeVar("T")

_END = object()  # the iterator is exhausted


class Prefetch(Generic[T]):
    """The items of ``items``, read ahead by one thread (at most ``depth`` waiting)."""

    def __init__(self, items: Iterator[T], depth: int = 2) -> None:
        self._items = items
        self._queue: queue.Queue = queue.Queue(maxsize=max(1, depth))
        self._stop = threading.Event()
        self._done = False
        self._thread = threading.Thread(target=self._run, name="imu-tui-read", daemon=True)
        self._thread.start()

    def _put(self, item: object) -> bool:
        """Queue ``item`` unless stopped (then False)."""
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self) -> None:
        try:
            for item in self._items:
                if not self._put((item, None)):
                    return
        except BaseException as exc:  # noqa: BLE001  # handed to the caller's thread
            self._put((_END, exc))
            return
        self._put((_END, None))

    def __iter__(self) -> Prefetch[T]:
        return self

    def __next__(self) -> T:
        if self._done:
            raise StopIteration
        item, exc = self._queue.get()
        if item is _END:
            self._done = True
            self._thread.join()
            if exc is not None:
                raise exc
            raise StopIteration
        return item

    def close(self) -> None:
        """Stop reading ahead (what was read is dropped) and wait for the thread."""
        self._stop.set()
        self._done = True
        self._thread.join(timeout=5.0)
