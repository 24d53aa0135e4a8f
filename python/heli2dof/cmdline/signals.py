"""Ctrl-C and SIGTERM end a command the same way: both raise KeyboardInterrupt in the main
thread, so that one handler per command removes what is half-written and says, in one line, what
is kept and what to run next (exit status 130), instead of a traceback or a silent death."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Any, Iterator

INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C


def _raise(_sig: int, _frame: Any) -> None:
    raise KeyboardInterrupt


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt as Ctrl-C does (main thread only: a
    command called from another thread keeps the signal handling it has)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
