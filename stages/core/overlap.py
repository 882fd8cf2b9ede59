"""Image files read and written on threads while a stage's own thread goes on with its work.

OpenCV's and OpenImageIO's PNG encoders and decoders let go of Python's lock, so a frame's file is
written (or the next one read) while the stage decodes video, finds landmarks or encodes. Both helpers
keep a bounded number of items in flight, so that a 300-frame video is never all in memory at once,
and both give back every error a thread met, in order: nothing is lost silently.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

Item = TypeVar("Item")
Result = TypeVar("Result")


def in_order(function: Callable[[Item], Result], items: Iterable[Item], workers: int = 2,
             ahead: int = 8) -> Iterator[Result]:  # fmt: skip
    """``function(item)`` for each of ``items``, in their order, computed by ``workers`` threads at most
    ``ahead`` items before the caller takes them."""
    with ThreadPoolExecutor(workers) as pool:
        pending: deque[Future] = deque()
        try:
            for item in items:
                pending.append(pool.submit(function, item))
                if len(pending) >= ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:  # the caller stopped early, or an item failed: no work left behind
                future.cancel()


class Background:
    """Calls run on one thread while the caller goes on; at most ``ahead`` wait at a time (``submit``
    then waits for the oldest). Leaving the ``with`` block waits for all of them, and an error of any
    call is raised there, or at the ``submit`` that waited for it."""

    def __init__(self, ahead: int = 4):
        self._ahead = ahead
        self._pool = ThreadPoolExecutor(1)
        self._pending: deque[Future] = deque()

    def __enter__(self) -> Background:
        return self

    def submit(self, function: Callable, *args) -> None:
        if len(self._pending) >= self._ahead:
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(function, *args))

    def __exit__(self, *exc_info) -> None:
        try:
            while self._pending:
                future = self._pending.popleft()
                if exc_info[0] is None:
                    future.result()
                else:  # the caller's own error goes on; what is queued behind it is not needed
                    future.cancel()
        finally:
            self._pool.shutdown(wait=True)
