"""The console's two folders — programs and curves — and nothing outside them.

A name from a request is a plain file name (no separators, no leading dot)
with the folder's extension; the file it names must resolve, links followed,
to a regular file inside the folder.  Anything else is "not found", so a
request cannot probe the rest of the disk.  Each program's check result is
kept until the program, or the curve store it was checked against, changes.
"""

from __future__ import annotations

import os
import re
import threading
from dataclasses import dataclass

from rbcnc.interp.compile import Compiled, compile_file
from rbcnc.interp.interpreter import Options

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._ -]{0,120}")
MAX_PROGRAM_BYTES = 1024 * 1024  # an upload larger than this is refused (a 1 MiB part program is ~40 000 lines)


class NotInFolder(LookupError):
    """A name that is not a file of the folder (the request gets 404)."""


def inside(folder: str, name: str, ext: str, must_exist: bool = True) -> str:
    """The path of ``name`` in ``folder``; NotInFolder for anything that is not plainly one of its files."""
    if not NAME.fullmatch(name) or not name.endswith(ext) or name.endswith(" ") or ".." in name:
        raise NotInFolder(name)
    root = os.path.realpath(folder)
    path = os.path.join(root, name)
    real = os.path.realpath(path)
    if not real.startswith(root + os.sep):
        raise NotInFolder(name)
    if must_exist and not os.path.isfile(real):
        raise NotInFolder(name)
    return path


def is_inside(folder: str, path: str) -> bool:
    """``path`` (links followed) lies in ``folder``."""
    root = os.path.realpath(folder)
    return os.path.realpath(path).startswith(root + os.sep)


@dataclass(slots=True)
class Checked:
    """A program's check, as the list and the program page show it."""

    name: str
    compiled: Compiled
    errors: int
    warnings: int
    cycle_time: float | None

    @property
    def status(self) -> str:
        return "errors" if self.errors else ("warnings" if self.warnings else "ok")


class ProgramFolder:
    """The programs folder and the check results of its programs."""

    def __init__(self, programs: str, curves: str, options: Options | None = None) -> None:
        self.root = os.path.realpath(programs)
        self.curves = os.path.realpath(curves)
        self.options = options or Options(curves_dir=self.curves)
        self._cache: dict[str, tuple[tuple, Checked]] = {}
        self._lock = threading.Lock()

    def names(self) -> list[str]:
        """The folder's programs (``*.rbp`` files, links into the folder included), by name."""
        try:
            entries = os.listdir(self.root)
        except OSError:
            return []
        found = []
        for name in entries:
            try:
                inside(self.root, name, ".rbp")
            except NotInFolder:
                continue
            found.append(name)
        return sorted(found, key=str.lower)

    def path(self, name: str) -> str:
        return inside(self.root, name, ".rbp")

    def _key(self, path: str) -> tuple:
        info = os.stat(path)
        try:
            store = os.stat(self.curves).st_mtime_ns  # a recorded curve is renamed in: the folder changes
        except OSError:
            store = None
        return (info.st_mtime_ns, info.st_size, info.st_ino, store)

    def check(self, name: str) -> Checked:
        """The program checked as ``rbcnc check`` does (cached until it or the curve store changes)."""
        from rbcnc.machine.motion import cycle_time

        path = self.path(name)
        key = self._key(path)
        with self._lock:
            cached = self._cache.get(name)
        if cached is not None and cached[0] == key:
            return cached[1]
        compiled = compile_file(path, self.options)
        errors, warnings = compiled.errors, compiled.warnings
        seconds = None
        if not errors and compiled.setup is not None and compiled.ops:
            seconds = cycle_time(compiled.ops, compiled.setup.machine)
        checked = Checked(name, compiled, errors, warnings, seconds)
        with self._lock:
            self._cache[name] = (key, checked)
        return checked

    def check_all(self) -> list[Checked]:
        found = []
        for name in self.names():
            try:
                found.append(self.check(name))
            except (NotInFolder, OSError):
                continue  # removed while listing
        return found
