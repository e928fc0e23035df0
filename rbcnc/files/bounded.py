"""Files read within a bound: never more than a file of their kind can hold.

A path may name something that is not a regular file of a known size: ``/dev/zero`` and
``/dev/urandom`` never end, and a size taken beforehand (``os.path.getsize``) is 0 for them.
Read whole, such a file takes memory or time without end.  So each reader says how much a
file of its kind may hold, and reads at most one byte more.
"""

from __future__ import annotations

import errno


class TooLarge(OSError):
    """More than a file of its kind may hold: an OSError, so that every reader's "cannot read" says it."""


def read_bounded(path: str, limit: int, kind: str) -> bytes:
    """The whole of ``path`` if it holds at most ``limit`` bytes; else :class:`TooLarge`, naming ``kind``."""
    with open(path, "rb") as handle:
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise TooLarge(errno.EFBIG, f"it holds more than {limit >> 20} MiB, more than {kind} holds")
    return data
