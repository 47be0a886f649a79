"""Ctrl-C held back while third-party code that would swallow it runs.

trimesh's optional imports (and others like them) catch ``BaseException`` so that a missing
extra never stops the import. A Ctrl-C that lands while they run becomes part of the
"missing" module instead of stopping the program: the import goes on, later fails with an
unrelated error (a ``TypeError`` at a class definition), and the command exits 1 with a
traceback instead of 130. :func:`deferred_interrupt` keeps such a Ctrl-C until the block
ends and raises it there.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["deferred_interrupt"]


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold SIGINT for the block; raise ``KeyboardInterrupt`` at its end if one came, in
    place of any exception the block raised (chained to it).

    Acts only in the main thread and only while Python's own SIGINT handler is installed
    (elsewhere signals are not delivered, or someone else handles them, e.g. a worker that
    ignores them); otherwise the block runs as it is.
    """
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    received: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, _frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if received:  # also when the block failed (a half-done import): Ctrl-C comes first
            raise KeyboardInterrupt
