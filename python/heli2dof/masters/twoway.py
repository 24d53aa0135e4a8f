"""Independent work split between this process and one forked child, for the second core of the
machine a scenario job usually runs on: the figures (half a second each) and the interface
table's rows (seconds each). The child inherits the closures and the runs they use, so only the
results cross over (pickled, through a pipe); where the system cannot fork, or has one core, the
work runs here in order. The results are those of running it in order: each item runs alone in
one process, the same code on the same data."""

from __future__ import annotations

import os
import pickle
import sys
from typing import Callable, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def split_map(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """[fn(x) for x in items], the odd-indexed items in a child process. An exception in the
    child is raised here (as itself, or as a RuntimeError with its message if it cannot be
    pickled), after this process's share is done or has failed."""
    if len(items) < 2 or not hasattr(os, "fork") or (os.cpu_count() or 1) < 2:
        return [fn(x) for x in items]
    r, w = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the child: its share, its answer, and out without running the parent's exit handlers
        os.close(r)
        code = 0
        try:
            payload = pickle.dumps((True, [fn(x) for x in items[1::2]]))
        except BaseException as e:  # noqa: BLE001 - whatever it was goes back to the parent
            code = 1
            try:
                payload = pickle.dumps((False, e))
            except Exception:  # noqa: BLE001
                payload = pickle.dumps((False, RuntimeError(f"{type(e).__name__}: {e}")))
        try:
            with os.fdopen(w, "wb") as f:
                f.write(payload)
        finally:
            os._exit(code)
    os.close(w)
    try:
        mine = [fn(x) for x in items[0::2]]
    finally:
        # Read before waiting: the child blocks on a full pipe until its answer is read.
        with os.fdopen(r, "rb") as f:
            data = f.read()
        os.waitpid(pid, 0)
    ok, theirs = pickle.loads(data) if data else (False, RuntimeError("the child process died without an answer"))
    if not ok:
        raise theirs
    return [(mine if i % 2 == 0 else theirs)[i // 2] for i in range(len(items))]
