"""Ctrl-C and SIGTERM end a command the same way: both raise KeyboardInterrupt in the main
thread, so that one handler per command removes what is half-written and says, in one line, what
is kept and what to run next (exit status 130), instead of a traceback or a silent death."""

from __future__ import annotations

import signal
import sys
import threading
import zipfile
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
    except KeyboardInterrupt:
        quiet_interrupted_zipfiles()
        raise
    finally:
        signal.signal(signal.SIGTERM, old)


def quiet_interrupted_zipfiles() -> None:
    """After an interrupt, drop the one message CPython prints for a ZipFile whose constructor the
    interrupt cut short: its `__del__` (at the next collection, often at exit, after the
    command's one line) fails on an attribute the constructor never set ("Exception ignored in
    ZipFile.__del__ ... AttributeError: '_writing'"), with a traceback. Every other unraisable
    exception still goes to the hook that was there."""
    previous = sys.unraisablehook
    if getattr(previous, "quiet_interrupted_zipfiles", False):
        return

    def hook(u: Any) -> None:
        if u.exc_type is AttributeError and getattr(u.object, "__qualname__", "") == zipfile.ZipFile.__del__.__qualname__:
            return
        previous(u)

    hook.quiet_interrupted_zipfiles = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook
