"""A cache folder only this user can write: ``$XDG_CACHE_HOME/rbcnc`` (else ``~/.cache/rbcnc``).

Created 0700; its owner and mode are checked before every use, and each file
is opened without following a symlink and checked the same way.  Nothing is
ever read back from the shared temporary folder.  A cache is an optimisation,
never a source of truth: every entry is keyed by the SHA-256 of the content
it came from, holds only what was validated, and is validated again when read.
``RBCNC_NO_CACHE=1`` turns it off.
"""

from __future__ import annotations

import os
import stat

MAX_ENTRY = 4 * 1024 * 1024


def folder() -> str | None:
    """The private cache folder, or None when there is none to be had safely."""
    if os.environ.get("RBCNC_NO_CACHE"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    if not os.path.isabs(base):
        return None
    path = os.path.join(base, "rbcnc")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.geteuid() or info.st_mode & 0o077:
        return None
    return path


def read(name: str) -> bytes | None:
    """The entry ``name`` (None: no cache, no such entry, or one that fails the checks private.read makes: a
    regular file of this user's that nobody else may write, at most MAX_ENTRY bytes, opened without following
    a symlink)."""
    from .private import read as read_private

    where = folder()
    if where is None:
        return None
    try:
        return read_private(os.path.join(where, name), MAX_ENTRY)
    except OSError:
        return None


def write(name: str, data: bytes) -> None:
    """Best effort: a cache that cannot be written is no cache."""
    import tempfile

    where = folder()
    if where is None or len(data) > MAX_ENTRY:
        return
    try:
        fd, temp = tempfile.mkstemp(dir=where, prefix=".tmp-")  # 0600, O_EXCL
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(temp, os.path.join(where, name))
    except OSError:
        try:
            os.unlink(temp)
        except OSError:
            pass
