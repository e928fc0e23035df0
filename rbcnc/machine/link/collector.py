"""The garbage collector kept from silencing the link while the drives watch it.

A full collection walks every container object of the process with the GIL
held: no thread runs, so neither the link's polls nor its watchdog keeper
send anything.  In a process that has gathered a few hundred thousand objects
(a console that has served a day of pages, a test worker) one such walk was
measured at 240–355 ms — longer than the drives' communication watchdog
(0.2 s by default), which then quick-stops and faults them mid-bend.

So for the time a link runs, everything that existed before it is moved to
the collector's permanent generation (:func:`gc.freeze`): later collections
walk only what the run itself made, which is small.  Nothing is lost:
cycles among the frozen objects are collected after the run
(:func:`gc.unfreeze`).  Runs in threads of one process share one freeze: the
heap is thawed when the last of them ends.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_runs = 0


@contextmanager
def held_off() -> Iterator[None]:
    """Freeze the heap for the body's duration (nested and concurrent uses share one freeze)."""
    global _runs
    with _lock:
        if _runs == 0:
            gc.freeze()
        _runs += 1
    try:
        yield
    finally:
        with _lock:
            _runs -= 1
            if _runs == 0:
                gc.unfreeze()
