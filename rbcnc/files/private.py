"""A folder of the user's own for what must stay private: ``$XDG_CONFIG_HOME/rbcnc`` (else ``~/.config/rbcnc``).

The OPC UA server's private key and its users' password hashes live here.
Unlike the cache (an optimisation that may be thrown away), what is here is
kept: a key made once, the users the operator added.  The folder is created
0700 and its owner and mode are checked before every use; a file in it is
opened without following a symlink, and refused unless it is the user's own
and nobody else may write it.  ``RBCNC_CONFIG`` names another folder (a test,
a second machine on one PC); it is held to the same checks.  The cache reads
its entries with the same :func:`read`.
"""

from __future__ import annotations

import os
import stat


class NotPrivate(OSError):
    """A folder or file others could write (or that is not the user's): refused, with what to do."""


def folder(*parts: str) -> str:
    """The private folder (and its sub-folders ``parts``), made 0700 if missing; NotPrivate when it is not."""
    base = os.environ.get("RBCNC_CONFIG")
    if not base:
        config = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
        base = os.path.join(config, "rbcnc")
    if not os.path.isabs(base):
        raise NotPrivate(f"{base}: the configuration folder must be an absolute path")
    path = base
    for part in ("", *parts):
        if part:
            path = os.path.join(path, part)
        os.makedirs(path, mode=0o700, exist_ok=True)
        check_folder(path)
    return path


def check_folder(path: str) -> None:
    info = os.lstat(path)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.geteuid():
        raise NotPrivate(f"{path} is not a folder of this user's own: rbcnc keeps nothing private there")
    if info.st_mode & 0o077:
        raise NotPrivate(f"{path} can be read or written by others (mode {stat.S_IMODE(info.st_mode):04o}): "
                         f"chmod 700 {path}")


def read(path: str, limit: int) -> bytes:
    """A private file's bytes (at most ``limit``): the user's own, a regular file, writable by nobody else."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid():
            raise NotPrivate(f"{path} is not a file of this user's own: not read")
        if info.st_mode & 0o022:
            raise NotPrivate(f"{path} can be written by others (mode {stat.S_IMODE(info.st_mode):04o}): "
                             f"chmod 600 {path}")
        chunks, size = [], 0
        while size <= limit:  # (the size read, not the one stat gave: a file may grow meanwhile)
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if info.st_size > limit or size > limit:
            raise NotPrivate(f"{path} is larger than {limit} bytes: not read")
        return b"".join(chunks)
    finally:
        os.close(fd)
