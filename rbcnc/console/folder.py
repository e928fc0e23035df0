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
from collections.abc import Callable
from dataclasses import dataclass

from rbcnc.interp.compile import Compiled, compile_file
from rbcnc.interp.interpreter import Options

from .work import Busy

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


class CurveStore:
    """The console's curve store: a folder (names are its ``*.yaml`` files) or the database store
    (names are its curves' names); nothing outside it is shown or recorded into."""

    def __init__(self, where: str) -> None:
        from rbcnc.store.curves import is_database

        self.database = is_database(where)
        if self.database:
            from rbcnc.store import postgres

            self.where = postgres.parse(where).store
        else:
            self.where = os.path.realpath(where)

    def ref(self, name: str) -> str:
        """The curve called ``name`` in the store; NotInFolder for anything else."""
        if not self.database:
            return inside(self.where, name, ".yaml")
        from rbcnc.store import postgres

        if not name or len(name) > postgres.NAME_LIMIT or any(ord(c) < 32 for c in name):
            raise NotInFolder(name)
        return f"{self.where}#{name}"

    def name_of(self, ref: str | None) -> str | None:
        """The store's name for ``ref``, None when ``ref`` is not in this store."""
        if ref is None:
            return None
        if self.database:
            return ref[len(self.where) + 1:] if ref.startswith(self.where + "#") else None
        return os.path.basename(ref) if is_inside(self.where, ref) else None

    def revision(self) -> object:
        """Changes whenever a curve of the store changes (a check against it may then differ)."""
        if self.database:
            from rbcnc.store import postgres

            try:
                return postgres.revision(self.where)
            except Exception:  # noqa: BLE001 - the check itself will say what is wrong with the store
                return None
        try:
            return os.stat(self.where).st_mtime_ns  # a recorded curve is renamed in: the folder changes
        except OSError:
            return None

    def all_trials(self) -> list:
        """Every trial of every curve in the store (for the history of parts)."""
        from rbcnc.forming.materials import FormingError
        from rbcnc.store.curves import read_curve

        refs: list[str] = []
        if self.database:
            from rbcnc.store import postgres

            try:
                refs = [f"{self.where}#{name}" for name in postgres.names(self.where)]
            except FormingError:
                return []
        else:
            try:
                refs = [os.path.join(self.where, entry) for entry in sorted(os.listdir(self.where))
                        if entry.endswith(".yaml") and is_inside(self.where, os.path.join(self.where, entry))]
            except OSError:
                return []
        found = []
        for ref in refs:
            try:
                found.extend(read_curve(ref).trials)
            except FormingError:
                continue  # a damaged curve: the history still shows the runs
        return found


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


LARGE_WHILE_LINKED = MAX_PROGRAM_BYTES  # bytes (the upload limit): a larger program is not checked while the drives run


class CheckedLater(Busy):
    """A large program is not checked while a run on the drives is under way (the page answers 503).

    The console's pages and the drive link share one process and one interpreter lock.  Parts of a check
    hold that lock without a pause: a 60 MB program's text was split into lines for 273 ms, and freeing its
    compile took 721 ms, in which no other thread ran — the link sent nothing, and the drives' communication
    watchdog stopped the run mid-bend (0x8130).  The longest such step measured 25-31 ms for a 1 MiB program
    (``LARGE_WHILE_LINKED``, the upload limit, some 70 000 short lines), 50-56 ms for 2 MiB and up to 124 ms
    for 2 MiB on a loaded machine; larger programs wait until the drives are at rest."""


class ProgramFolder:
    """The programs folder and the check results of its programs."""

    def __init__(self, programs: str, curves: str, options: Options | None = None) -> None:
        self.root = os.path.realpath(programs)
        self.store = CurveStore(curves)
        self.curves = self.store.where
        self.options = options or Options(curves_dir=self.curves)
        self._cache: dict[str, tuple[tuple, Checked]] = {}
        self._lock = threading.Lock()
        self._worker: threading.Thread | None = None
        self.drives_watch: Callable[[], bool] = lambda: False  # a run on the drives is under way (the console's)

    def _entries(self) -> dict[str, os.stat_result]:
        """The folder's programs (``*.rbp`` files, links into the folder included) with their status:
        one directory scan, a path resolved only for a link."""
        found: dict[str, os.stat_result] = {}
        try:
            scan = os.scandir(self.root)
        except OSError:
            return found
        with scan:
            for entry in scan:
                name = entry.name
                if not name.endswith(".rbp") or not NAME.fullmatch(name) or ".." in name or name.endswith(" "):
                    continue
                try:
                    if entry.is_symlink():
                        inside(self.root, name, ".rbp")
                        found[name] = os.stat(entry.path)
                    elif entry.is_file(follow_symlinks=False):
                        found[name] = entry.stat(follow_symlinks=False)
                except (NotInFolder, OSError):
                    continue
        return found

    def names(self) -> list[str]:
        return sorted(self._entries(), key=str.lower)

    def path(self, name: str) -> str:
        return inside(self.root, name, ".rbp")

    def _store(self) -> object:
        return self.store.revision()

    @staticmethod
    def _key(info: os.stat_result, store: object) -> tuple:
        return (info.st_mtime_ns, info.st_size, info.st_ino, store)

    def check(self, name: str) -> Checked:
        """The program checked as ``rbcnc check`` does (cached until it or the curve store changes)."""
        from rbcnc.machine.motion import cycle_time

        path = self.path(name)
        key = self._key(os.stat(path), self._store())
        with self._lock:
            cached = self._cache.get(name)
        if cached is not None and cached[0] == key:
            return cached[1]
        self.large_waits(name, key[1], "checked")
        compiled = compile_file(path, self.options)
        errors, warnings = compiled.errors, compiled.warnings
        seconds = None
        if not errors and compiled.setup is not None and compiled.ops:
            seconds = cycle_time(compiled.ops, compiled.setup.machine)
        checked = Checked(name, compiled, errors, warnings, seconds)
        with self._lock:
            self._cache[name] = (key, checked)
        return checked

    def large_waits(self, name: str, size: int, what: str) -> None:
        """CheckedLater where a program of ``size`` bytes is past LARGE_WHILE_LINKED and the drives run."""
        if size > LARGE_WHILE_LINKED and self.drives_watch():
            raise CheckedLater(f"{name} ({size / (1 << 20):.1f} MB) is {what} once the run on the drives has "
                               "ended: a program this large would hold up the link to them")

    def listing(self) -> tuple[list[tuple[str, Checked | None]], bool]:
        """Every program with its check where it is still true (the program and the store unchanged),
        at once; the rest are checked in the background (one worker), and the second value says so."""
        entries = self._entries()
        store = self._store()
        rows: list[tuple[str, Checked | None]] = []
        with self._lock:
            for name in sorted(entries, key=str.lower):
                cached = self._cache.get(name)
                fresh = cached is not None and cached[0] == self._key(entries[name], store)
                rows.append((name, cached[1] if cached is not None and fresh else None))
        pending = [name for name, checked in rows if checked is None]
        if pending:
            self.check_later(pending)
        return rows, bool(pending)

    def check_later(self, names: list[str]) -> None:
        with self._lock:
            if self._worker is not None and self._worker.is_alive():
                return
            self._worker = threading.Thread(target=self._check_names, args=(names,), name="rbcnc-check", daemon=True)
            self._worker.start()

    def _check_names(self, names: list[str]) -> None:
        for name in names:
            try:
                self.check(name)
            except (NotInFolder, OSError, CheckedLater):
                continue  # (a large one is checked by the first listing after the run)


def source_lines(path: str) -> list[str]:
    """A program's lines as the pages show them (undecodable bytes replaced; at most 2 MiB read)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            return handle.read(2 * MAX_PROGRAM_BYTES).splitlines()
    except OSError:
        return []
