"""The garbage collector held off while work must not pause, process-wide.

A full collection walks every container object of the process with the GIL
held: no thread runs, so a drive link's polls and its watchdog keeper send
nothing meanwhile.  Measured: in a process that has gathered a few hundred
thousand objects (a console after a long day, a test worker) one walk took
240-355 ms, past the drives' communication watchdog (0.2 s by default), which
then quick-stops and faults them mid-bend.  (A very large program compiled in
another thread holds the interpreter lock in other long steps too: the console
keeps those off a run on the drives, console/folder.py.)

So while anyone holds the collector off (:func:`held_off`):

- no collection runs by itself (``gc.disable``): the objects another thread
  makes meanwhile are not walked either;
- what existed when the first hold began is out of reach even of an explicit
  ``gc.collect()`` (``gc.freeze``).

When the last hold ends the collector gets everything back.  A linked run holds
it for the run (the garbage it leaves is bounded by the run: its records hold no
cycles, and refcounting frees the rest); a compile holds it while it builds the
AST and the canon, which hold no cycles, and where collections cost a fifth of
its time.  The holds nest and run in any threads: one ending never turns the
collector back on under another (a compile in the console's page thread ending
during a run did, when each saved and restored ``gc.isenabled()`` itself).
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_lock = threading.Lock()
_holds = 0
_was_enabled = True  # the collector's state when the first hold began
_froze = False  # a hold with ``freeze`` (a run) froze the heap


@contextmanager
def held_off(freeze: bool = False) -> Iterator[None]:
    """No automatic collection while the body runs; with ``freeze`` (a run), the heap that exists now is out of
    the collector's reach until the last hold ends."""
    global _holds, _was_enabled, _froze
    with _lock:
        if _holds == 0:
            _was_enabled = gc.isenabled()
            gc.disable()
        if freeze and not _froze:
            gc.freeze()
            _froze = True
        _holds += 1
    try:
        yield
    finally:
        with _lock:
            _holds -= 1
            if _holds == 0:
                if _froze:
                    gc.unfreeze()
                    _froze = False
                if _was_enabled:
                    gc.enable()
