"""The run journal: what was sent to the drives and what they reached, as it happens.

A journal is data that must survive the run it describes: it is created
exclusively (``O_EXCL``), an existing journal is rotated to ``.1``, ``.2`` …
(never overwritten), and a path that holds anything else is refused before
anything is written or connected.  One JSON object per line, each written with
one ``write`` and fsynced before the link goes on: ``start`` (the program, the
SHA-256 of its content and of its canon), ``sent`` before a set-point goes out,
``done`` once it is reached, ``fault_reset``, ``resume``, ``stopped`` (why, and
the axes quick-stopped) and ``end``.  A write that fails raises
:class:`JournalError`; the link stops the machine before it reports it.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field

from rbcnc.files.bounded import TooLarge, read_bounded

FORMAT = 1  # the journal format version, in every start line
MAX_BYTES = 64 * 1024 * 1024  # a journal larger than this is not a journal rbcnc wrote


class JournalError(Exception):
    """A journal that cannot be created, written or read; ``str`` says why in plain words."""


def sha256_file(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def canon_digest(ops) -> str:
    """SHA-256 of the canon's trace: a resume is refused when the program now compiles to other moves."""
    from rbcnc.canon import format_op

    digest = hashlib.sha256()
    for op in ops:
        digest.update(format_op(op).encode())
        digest.update(b"\n")
    return digest.hexdigest()


def _plain(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "the disk is full"
    if exc.errno == errno.EDQUOT:
        return "the disk quota is used up"
    if exc.errno == errno.EIO:
        return "an input/output error (failing disk?)"
    return exc.strerror or str(exc)


def _cut(fd: int) -> bool:
    """The file's last line was cut short (a run died mid-write): end it before appending."""
    size = os.fstat(fd).st_size
    return bool(size) and os.pread(fd, 1, size - 1) != b"\n"


def append_line(path: str, line: bytes) -> None:
    """Append one whole line to a JSON-lines file (created if missing), fsynced; a cut last
    line is ended first, so the new one stands on its own."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        data = (b"\n" if _cut(fd) else b"") + line
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def is_journal(path: str) -> bool:
    """True when the file's first line is an rbcnc journal's start line."""
    try:
        with open(path, "rb") as handle:
            first = handle.readline(64 * 1024)
        record = json.loads(first)
    except (OSError, ValueError):
        return False
    return isinstance(record, dict) and record.get("event") == "start" and record.get("rbcnc_journal") == FORMAT


def prepare(path: str) -> None:
    """Refuse a path that exists and is not a journal (nothing is written)."""
    if os.path.lexists(path) and not (os.path.isfile(path) and not os.path.islink(path) and is_journal(path)):
        raise JournalError(f"{path} exists and is not an rbcnc journal; it is left as it is "
                           "(name another file with --journal)")


def rotate(path: str) -> str | None:
    """Move an existing journal to the first free ``PATH.N``; the new name (None: nothing to move)."""
    if not os.path.lexists(path):
        return None
    prepare(path)
    for number in range(1, 10_000):
        target = f"{path}.{number}"
        if not os.path.lexists(target):
            try:
                os.link(path, target)  # fails if target appeared meanwhile: never overwrites
            except FileExistsError:
                continue
            except OSError as exc:
                raise JournalError(f"cannot keep the previous journal {path} as {target}: {_plain(exc)}") from None
            os.unlink(path)
            return target
    raise JournalError(f"{path}: 9999 earlier journals beside it; move some away")


def _who(path: str) -> str:
    """Who writes the journal at ``path``: when its run started, its process and its drives, as its start line
    says (numbers and an address only: nothing else of the file is shown)."""
    import re

    try:
        with open(path, "rb") as handle:
            first = json.loads(handle.readline(64 * 1024))
    except (OSError, ValueError, RecursionError):
        return ""
    if not isinstance(first, dict):
        return ""
    said = []
    if isinstance(first.get("t"), (int, float)) and math.isfinite(first["t"]):
        said.append("started " + time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(first["t"])))
    if isinstance(first.get("pid"), int):
        said.append(f"process {first['pid']}")
    endpoint = first.get("endpoint")
    if isinstance(endpoint, str) and re.fullmatch(r"[\w.\-\[\]:]{1,80}", endpoint):
        said.append(f"drives at {endpoint}")
    return f" ({', '.join(said)})" if said else ""


def lock(path: str):
    """Hold the journal at ``path`` for one run (an OS lock, released when the run ends or dies): a second run
    of the same program file is refused, naming the first, and never touches its journal."""
    from filelock import FileLock, Timeout

    held = FileLock(os.path.realpath(path) + ".lock", timeout=0)
    try:
        held.acquire()
    except Timeout:
        raise JournalError(f"the journal {path} is being written by another run{_who(path)}: wait for that run "
                           "to end, or give this one a journal of its own with --journal") from None
    except OSError as exc:
        raise JournalError(f"cannot lock the journal {path}: {_plain(exc)}") from None
    return held


def check_free(path: str) -> None:
    """Refuse at once a journal another run holds (before anything is compiled against the drives); the run
    takes the lock itself when it opens the journal."""
    lock(path).release()


class Journal:
    """An open journal, held by this run (``lock``); every :meth:`write` is on disk when it returns."""

    def __init__(self, path: str, fd: int, held=None) -> None:
        self.path = path
        self.fd = fd
        self.lines = 0
        self.held = held

    @classmethod
    def create(cls, path: str) -> Journal:
        """A new journal at ``path`` (an earlier one is rotated first), held for this run."""
        held = lock(path)
        try:
            rotate(path)
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0), 0o644)
        except OSError as exc:
            held.release()
            raise JournalError(f"cannot create the journal {path}: {_plain(exc)}") from None
        except BaseException:
            held.release()
            raise
        return cls(path, fd, held)

    @classmethod
    def append_to(cls, path: str) -> Journal:
        """Reopen an existing journal to go on with it (a cut last line is ended first), held for this run."""
        held = lock(path)
        try:
            fd = os.open(path, os.O_RDWR | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0))
        except OSError as exc:
            held.release()
            raise JournalError(f"cannot reopen the journal {path}: {_plain(exc)}") from None
        journal = cls(path, fd, held)
        if _cut(fd):
            journal._put(b"\n")
        return journal

    def _put(self, data: bytes) -> None:
        try:
            view = memoryview(data)
            while view:
                written = os.write(self.fd, view)
                view = view[written:]
            os.fsync(self.fd)
        except OSError as exc:
            raise JournalError(f"the journal {self.path} could not be written: {_plain(exc)}") from None

    def write(self, **record) -> None:
        record.setdefault("t", round(time.time(), 6))
        self._put((json.dumps(record) + "\n").encode())
        self.lines += 1

    def close(self) -> None:
        if self.fd >= 0:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = -1
        if self.held is not None:
            self.held.release()
            self.held = None


@dataclass(slots=True)
class JournalRecord:
    """A journal as read back: its events, and whether its last line was cut."""

    path: str
    events: list = field(default_factory=list)
    cut_line: int | None = None  # 1-based number of a last line that is not whole JSON
    bad_lines: list = field(default_factory=list)  # other lines that are not JSON (not written by rbcnc)

    @property
    def start(self) -> dict:
        """The start event ({} when the journal has none)."""
        return self.events[0] if self.events and self.events[0].get("event") == "start" else {}

    def done_indices(self) -> list[int]:
        return [e["index"] for e in self.events if e.get("event") == "done" and isinstance(e.get("index"), int)]

    def next_index(self) -> int:
        """The first operation the journal does not mark done (after the last start or resume)."""
        done = self.done_indices()
        return max(done) + 1 if done else 0

    def sent_without_done(self, index: int) -> dict | None:
        for event in reversed(self.events):
            if event.get("event") == "sent" and event.get("index") == index:
                return event
        return None

    def ended(self) -> bool:
        return any(e.get("event") == "end" for e in self.events)

    def adjusted(self) -> dict[int, tuple[str, float]]:
        """index -> (axis, feed) of every correction the force loop sent and saw done (a resume keeps them)."""
        return self._side_roll_feeds("adjusted")

    def inline_feeds(self) -> dict[int, tuple[str, float]]:
        """index -> (axis, feed) of every piece of a continuous pass the gauge along it corrected (inline_feed)."""
        return self._side_roll_feeds("inline_feed")

    def _side_roll_feeds(self, kind: str) -> dict[int, tuple[str, float]]:
        """index -> (axis, feed) of the ``kind`` lines that name a side roll and a finite feed (others ignored)."""
        found: dict[int, tuple[str, float]] = {}
        for e in self.events:
            if e.get("event") != kind:
                continue
            index, axis, feed = e.get("index"), e.get("axis"), e.get("feed")
            if isinstance(index, int) and not isinstance(index, bool) and axis in ("X1", "X2") \
                    and isinstance(feed, (int, float)) and not isinstance(feed, bool) and math.isfinite(feed):
                found[index] = (axis, float(feed))
        return found

    def finished(self) -> bool:
        """The part is done: the end line is there, or every operation the start line counted is done
        (a run that died writing its end line).  The one reading ``journal show`` and ``--resume`` share."""
        moves = self.start.get("moves")
        return self.ended() or (isinstance(moves, int) and not isinstance(moves, bool) and moves > 0
                                and self.next_index() >= moves)


INDEXED = ("sent", "done")  # events that name an operation by its index



@dataclass(slots=True)
class Glance:
    """A journal at a glance, for a page: how far the run got and its last events, read from its first line
    and its end only (a 30 MB journal took 1.9 s to read whole, and a page must hold nothing up so long)."""

    path: str
    start: dict
    next_index: int  # the operation after the last one done (operations 0 … next_index - 1 are done)
    ended: bool
    stopped: dict | None  # the last stopped line
    tail: list  # the last events, in order
    more: bool  # the journal holds events before ``tail``
    cut_line: bool  # its last line is cut short

    def finished(self) -> bool:
        moves = self.start.get("moves")
        return self.ended or (isinstance(moves, int) and not isinstance(moves, bool) and moves > 0
                              and self.next_index >= moves)


GLANCE_BYTES = 1 << 20  # read from a journal's end at a time


def glance(path: str, tail: int = 200) -> Glance:
    """The journal at ``path`` at a glance (JournalError when it cannot be read or is not a journal): its first
    line, and its end back to its last done line (a megabyte at a time; the last one usually suffices).  Done
    lines follow one another in a journal, so the last says how far the run got; ``read`` checks every line,
    for a resume."""

    def parsed(raw: bytes) -> dict | None:
        try:
            event = json.loads(raw)
        except (ValueError, RecursionError):
            return None
        return event if isinstance(event, dict) and _malformed(event) is None else None

    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            if size > MAX_BYTES:
                raise JournalError(f"{path} is larger than {MAX_BYTES >> 20} MB: not a journal rbcnc wrote")
            first = parsed(handle.readline(64 * 1024))
            if first is None or first.get("event") != "start" or first.get("rbcnc_journal") != FORMAT:
                raise JournalError(f"{path} is not an rbcnc journal (its first line is not a journal start)")
            end = b""
            at = size
            while at > 0:
                at = max(0, at - GLANCE_BYTES)
                handle.seek(at)
                end = handle.read(GLANCE_BYTES) + end
                if b'{"event": "done"' in end or len(end) >= MAX_BYTES:
                    break
    except OSError as exc:
        raise JournalError(f"cannot read the journal {path}: {_plain(exc)}") from None
    lines = end.split(b"\n")
    cut = bool(lines[-1]) and parsed(lines[-1]) is None
    whole = lines[1:] if at > 0 else lines  # (the first piece of a chunk may be part of a line)
    shown: list[dict] = []
    done = stopped = None
    for raw in reversed(whole):  # from the end: only the lines shown, the last done and the last stop are parsed
        if len(shown) < tail and raw:
            event = parsed(raw)
            if event is not None:
                shown.append(event)
        if done is None and b'{"event": "done"' in raw:
            done = parsed(raw)
        if stopped is None and b'{"event": "stopped"' in raw:
            stopped = parsed(raw)
        if len(shown) >= tail and done is not None and stopped is not None:
            break
    more = at > 0 or sum(1 for raw in whole if raw) > len(shown)
    shown.reverse()
    ended = end.find(b'{"event": "end"') >= 0
    return Glance(path, first, done["index"] + 1 if done else 0, ended,
                  stopped, shown, more, cut)


def _malformed(event: dict) -> str | None:
    """What is wrong with a parsed line's structure (None: nothing); never its content."""
    kind = event.get("event")
    if not isinstance(kind, str):
        return "no event name"
    if kind in INDEXED:
        index = event.get("index")
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            return f"a {kind} line's operation index must be a whole number 0 or more"
        if not isinstance(event.get("axes", {}), dict):
            return f"a {kind} line's axes must be a mapping"
    if kind == "stopped" and event.get("index") is not None and (
            isinstance(event["index"], bool) or not isinstance(event["index"], int) or event["index"] < 0):
        return "a stopped line's operation index must be a whole number 0 or more"
    return None


def read(path: str) -> JournalRecord:
    """Read a journal back; a cut last line is noted, not an error."""
    try:
        data = read_bounded(path, MAX_BYTES, "a journal rbcnc wrote")
    except TooLarge:
        raise JournalError(f"{path} is larger than {MAX_BYTES >> 20} MB: not a journal rbcnc wrote") from None
    except OSError as exc:
        raise JournalError(f"cannot read the journal {path}: {_plain(exc)}") from None
    found = JournalRecord(path)
    lines = data.split(b"\n")
    last = len(lines) - (1 if lines and lines[-1] == b"" else 0)
    for number, raw in enumerate(lines[:last], 1):
        if not raw.strip():
            continue
        try:
            event = json.loads(raw)
            if not isinstance(event, dict):
                raise ValueError
        except (ValueError, RecursionError):  # RecursionError: nested past the decoder's depth, not a journal line
            if number == last:
                found.cut_line = number
            else:
                found.bad_lines.append(number)
            continue
        problem = _malformed(event)
        if problem is not None:
            raise JournalError(f"{path}: line {number} is not a journal line rbcnc wrote ({problem}); the journal "
                               "was changed by hand or damaged, and a resume from it could move the machine wrongly")
        found.events.append(event)
    if found.start.get("rbcnc_journal") != FORMAT:
        raise JournalError(f"{path} is not an rbcnc journal (its first line is not a journal start)")
    return found
