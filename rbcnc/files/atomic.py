"""Files written whole or not at all: the one way rbcnc replaces a file.

A temporary file beside the target, fsynced, then renamed over it; a symlink
is written through; the file keeps its mode (and owner where allowed); the
folder is fsynced so the rename survives a power cut.  Nothing is truncated
before the new content is safe on disk.
"""

from __future__ import annotations

import os
import tempfile


def write_atomic(path: str, data: str | bytes, new_mode: int | None = None) -> None:
    """Replace ``path`` with ``data``: all of it or, if anything fails, none of it.

    A symlink is written through (the temporary file is made beside its
    target, which is replaced); the file keeps its mode, and its owner and
    group where this user may set them.  A new file gets ``new_mode`` (a private
    file: 0o600), else what the umask leaves of 0o666."""
    target = os.path.realpath(path)
    folder = os.path.dirname(target)
    try:
        before = os.stat(target)
    except FileNotFoundError:
        before = None
    try:
        handle = tempfile.NamedTemporaryFile("wb", dir=folder, prefix=".~", suffix=".tmp", delete=False)
    except OSError as exc:  # name the file the user asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, path) from None
    try:
        with handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
            handle.flush()
            if before is not None:
                os.fchmod(handle.fileno(), before.st_mode & 0o7777)
                try:
                    os.fchown(handle.fileno(), before.st_uid, before.st_gid)
                except OSError:
                    pass  # not ours to give away: the mode is kept, the owner becomes this user
            else:
                umask = os.umask(0)
                os.umask(umask)
                os.fchmod(handle.fileno(), (0o666 & ~umask) if new_mode is None else new_mode)
            os.fsync(handle.fileno())
        os.replace(handle.name, target)
    except BaseException:
        try:
            os.unlink(handle.name)
        except OSError:
            pass
        raise
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
