"""The curve store behind one interface: a curve file, a folder of them, or a PostgreSQL database
(``postgresql://…``, postgres.py) — read, create, record, find.

Writing is atomic (a temporary file in the same folder, fsync,
rename, fsync of the folder) and every read-modify-write holds a file lock
(filelock), so processes recording at once lose nothing and a writer killed
half-way leaves the last good file.  Nothing is written until the new content
has been built and checked.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import replace

from rbcnc.files.atomic import write_atomic
from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve, identity
from rbcnc.forming.materials import FormingError

from .document import (
    MAX_CURVE_BYTES,
    CurveFileError,
    DamagedStore,
    already_recorded,
    describe,
    measured_as,
    parse_curve,
    render_curve,
)

LOCK_TIMEOUT = 60.0  # s

DATABASE_SCHEMES = ("postgresql://", "postgres://")


def is_database(where: str | None) -> bool:
    """``where`` names the PostgreSQL store (``postgresql://…``) rather than a file or folder."""
    return isinstance(where, str) and where.startswith(DATABASE_SCHEMES)


def read_curve(path: str, max_feed: float | None = None) -> Curve:
    if is_database(path):
        from rbcnc.store import postgres

        return postgres.read(path, max_feed)
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_CURVE_BYTES + 1)
    except FileNotFoundError:
        raise CurveFileError(f"curve file {path} does not exist") from None
    except OSError as exc:
        raise CurveFileError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    return parse_curve(data, path, max_feed)


def _lock(path: str):
    from filelock import FileLock

    return FileLock(os.path.realpath(path) + ".lock", timeout=LOCK_TIMEOUT)  # the target's, through a symlink


def _what_is_there(path: str) -> str:
    """What an existing file holds, in a word (never its content)."""
    try:
        curve = read_curve(path)
    except FormingError:
        return "it is empty" if os.path.isfile(path) and os.path.getsize(path) == 0 else "it is not a curve file"
    count = len(curve.trials)
    return f"a curve with {count} trial{'s' if count != 1 else ''} that would be lost" if count else "an empty curve"


def create_curve(path: str, curve: Curve, overwrite: bool = False) -> None:
    if is_database(path):
        from rbcnc.store import postgres

        return postgres.create(path, curve)
    text = render_curve(curve)
    parse_curve(text, path)  # what is written must read back
    with _lock(path):
        if os.path.exists(path) and not overwrite:
            raise CurveFileError(f"{path} already exists: {_what_is_there(path)}; rbcnc never overwrites a file "
                                 "it did not make now (use another name, or remove it yourself)")
        write_atomic(path, text)


def record_trial(path: str, trial: Trial, expect: tuple | None = None, run: dict | None = None) -> Curve:
    """Add one measured bend to the curve at ``path`` (locked read-modify-write; in the database
    store one transaction, with ``run``, the run record it measures)."""
    return record_once(path, trial, None, False, expect, run)[0]


def record_once(path: str, trial: Trial, key: str | None, replace_earlier: bool = False, expect: tuple | None = None,
                run: dict | None = None) -> tuple[Curve, Trial | None]:
    """Add one measured bend unless the measurement ``key`` names is in the curve already (then
    :class:`AlreadyRecorded`, or with ``replace_earlier`` that trial replaced): checked under the
    same lock or transaction as the write, so two presses of one form record one trial.  The
    curve as written, and the trial replaced (None: added)."""
    if not trial.d > 0 or not trial.R > 0 or not math.isfinite(trial.d) or not math.isfinite(trial.R):
        raise FormingError(f"a trial needs a positive feed and radius, not d={trial.d:g} R={trial.R:g}")
    if is_database(path):
        from rbcnc.store import postgres

        return postgres.record(path, trial, expect, run, key, replace_earlier)
    with _lock(path):
        curve = read_curve(path)
        if expect is not None and curve.key() != expect:
            raise CurveFileError(f"{path} belongs to {describe(curve)}, not to this program's machine, material and section")
        earlier = None if key is None else measured_as(curve.trials, key)
        trials = list(curve.trials)
        if earlier is not None and not replace_earlier:
            raise already_recorded(path, earlier, trials[earlier])
        replaced = None
        if earlier is not None:
            replaced, trials[earlier] = trials[earlier], trial
        else:
            trials.append(trial)
        updated = replace(curve, trials=trials)
        text = render_curve(updated)
        parse_curve(text, path)
        write_atomic(path, text)
    return updated, replaced


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-")


def store_name(machine: str, material: str, section: dict) -> str:
    dims = "-".join(f"{k}{v:g}" for k, v in section.items() if k != "kind")
    return f"{_slug(machine)}_{_slug(material)}_{_slug(str(section.get('kind')))}-{_slug(dims)}.yaml"


def store_curve(store: str, machine: str, material: str, section: dict) -> str:
    """Where the store keeps a new curve of this machine, material and section."""
    name = store_name(machine, material, section)
    if is_database(store):
        from rbcnc.store import postgres

        return postgres.parse(store).curve(name.removesuffix(".yaml")).shown
    return os.path.join(store, name)


def find_in_store(folder: str, machine: str, material: str, section: dict) -> str | None:
    """The store's curve for this machine, material and section, if there is one."""
    if is_database(folder):
        from rbcnc.store import postgres

        return postgres.find(folder, machine, material, section)
    if not os.path.isdir(folder):
        return None
    want = identity(machine, material, section)
    found: list[str] = []
    for name in sorted(os.listdir(folder)):
        if not name.endswith((".yaml", ".yml")) or name.startswith(".~"):
            continue
        candidate = os.path.join(folder, name)
        try:
            if read_curve(candidate).key() == want:
                found.append(candidate)
        except FormingError as exc:  # it may be this part's curve: never read as no curve
            raise DamagedStore(f"the curve store holds a damaged curve: {exc}; it may be this part's, so nothing "
                               "is compiled from the prior in its place — repair it (or restore it from a backup), "
                               "or move it out of the store") from None
    if len(found) > 1:
        raise DamagedStore(f"two curves in the store for {machine}, {material}, {section.get('kind')}: "
                           f"{found[0]} and {found[1]}; keep one (merge their trials with rbcnc curve record)")
    return found[0] if found else None
