"""The curve store on PostgreSQL (psycopg 3), for a shop's fleet.

A store is ``postgresql://USER@HOST:PORT/DB``; one curve in it is
``postgresql://USER@HOST:PORT/DB#NAME``.  A curve is found by machine,
material and section, as in a folder store.  Passwords come from
``PGPASSWORD`` or ``~/.pgpass`` (libpq's own lookup), never from the URL, and
no message or log names one.

Every record is one transaction at READ COMMITTED that first takes the
curve's row lock (``SELECT … FOR UPDATE``): records of one curve from any
number of processes and hosts queue on that lock, each sees the trials
committed before it, and takes the next sequence number; a writer killed
mid-transaction leaves nothing (PostgreSQL rolls it back).  Every trial keeps
who recorded it (the operating-system user, the host, the database role),
when, and from which program and run record.  Every query is parameterised.

The schema is rbcnc's own and versioned (:data:`MIGRATIONS`); ``rbcnc db
upgrade URL`` brings a database to the current version, and every other
command refuses a database that is not at it.
"""

from __future__ import annotations

import getpass
import json
import socket
from dataclasses import dataclass
from typing import Any
from urllib.parse import unquote, urlsplit

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve, identity
from rbcnc.forming.materials import FormingError

from .document import FORMAT, already_recorded, curve_from_doc, describe, measured_as

CONNECT_TIMEOUT = 4  # s: an unreachable server is named within 5 s
NAME_LIMIT = 200


class StoreError(FormingError):
    """The database store cannot do it; the message names the host and the reason (never a password)."""


class NoSuchCurve(StoreError):
    """The store holds no curve of that name."""


@dataclass(frozen=True, slots=True)
class Location:
    user: str | None
    host: str
    port: int
    database: str
    name: str | None  # the curve (after '#'), None for the store itself
    query: str = ""

    @property
    def store(self) -> str:
        """The store's URL as shown (never a password)."""
        user = f"{self.user}@" if self.user else ""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"postgresql://{user}{host}:{self.port}/{self.database}"

    @property
    def shown(self) -> str:
        return self.store + (f"#{self.name}" if self.name else "")

    def curve(self, name: str) -> Location:
        return Location(self.user, self.host, self.port, self.database, name, self.query)

    def conninfo(self) -> dict[str, Any]:
        info: dict[str, Any] = {"host": self.host, "port": self.port, "dbname": self.database,
                                "connect_timeout": CONNECT_TIMEOUT, "application_name": "rbcnc"}
        if self.user:
            info["user"] = self.user
        for part in filter(None, self.query.split("&")):
            key, _, value = part.partition("=")
            if key in ("sslmode", "sslrootcert", "sslcert", "sslkey", "target_session_attrs"):
                info[key] = unquote(value)
        return info


def parse(url: str) -> Location:
    """``postgresql://USER@HOST:PORT/DB[#NAME]``; a password in it is refused (it would be in the shell's history)."""
    try:
        parts = urlsplit(url)
        port = parts.port or 5432
    except ValueError:
        raise StoreError("a database store is postgresql://USER@HOST:PORT/DB (a curve in it: …/DB#NAME)") from None
    if parts.password is not None:
        raise StoreError("the store's URL holds a password: leave it out and put it in PGPASSWORD or ~/.pgpass "
                         "(the URL is shown in messages and kept in run records)")
    database = unquote(parts.path.lstrip("/"))
    if not parts.hostname or not database or "/" in database:
        raise StoreError("a database store is postgresql://USER@HOST:PORT/DB (a curve in it: …/DB#NAME)")
    name = unquote(parts.fragment) if parts.fragment else None
    if name is not None and (len(name) > NAME_LIMIT or not name.strip() or any(ord(c) < 32 for c in name)):
        raise StoreError(f"a curve's name is 1 … {NAME_LIMIT} printable characters")
    user = unquote(parts.username) if parts.username else None
    return Location(user, parts.hostname, port, database, name, parts.query)


# ---------------------------------------------------------------------- the connection
_connections: dict[Location, Any] = {}


def _reason(exc: Exception) -> str:
    """The server's or libpq's own reason, on one line (it names no password)."""
    text = str(exc).strip().splitlines()
    lines = [line.strip() for line in text if line.strip()]
    for line in reversed(lines):
        if "failed:" in line:
            return line.rsplit("failed:", 1)[1].strip()
    return lines[-1] if lines else type(exc).__name__


def _store_key(where: Location) -> Location:
    """The store a location is in (its connection is the store's, whichever curve is named)."""
    return where.curve("") if where.name else where


def connect(where: Location):
    """A connection to the store (one per process and store, reused), or StoreError naming the host and why."""
    import psycopg

    key = _store_key(where)
    found = _connections.get(key)
    if found is not None and not found.closed:
        try:  # a long-lived process (the console, the language server): the server may have closed it since
            found.execute("SELECT 1")
            found.rollback()
            return found
        except psycopg.Error:
            _connections.pop(key, None)
            try:
                found.close()
            except psycopg.Error:
                pass
    try:
        conn = psycopg.connect(**where.conninfo(), autocommit=False)
    except psycopg.OperationalError as exc:
        raise StoreError(f"cannot connect to the curve store at {where.host}:{where.port} (database {where.database}): "
                         f"{_reason(exc)}") from None
    _connections[key] = conn
    return conn


def _failed(where: Location, exc: Exception) -> StoreError:
    import psycopg

    if isinstance(exc, (psycopg.errors.UndefinedTable, psycopg.errors.UndefinedColumn)):
        return StoreError(f"the curve store {where.store} is not at this rbcnc's schema (version {LATEST}): "
                          f"run rbcnc db upgrade {where.store}")
    if isinstance(exc, psycopg.errors.InsufficientPrivilege):
        return StoreError(f"the curve store {where.store}: this role may not do that ({_reason(exc)})")
    if isinstance(exc, psycopg.OperationalError):
        return StoreError(f"the curve store at {where.host}:{where.port} went away: {_reason(exc)}")
    return StoreError(f"the curve store {where.store}: {_reason(exc)}")


class _Transaction:
    """One transaction on the store's connection: commits whole or rolls back; errors as StoreError."""

    def __init__(self, where: Location) -> None:
        self.where = where
        self.conn = connect(where)

    def __enter__(self):
        return self.conn.cursor()

    def __exit__(self, kind, exc, tb) -> None:
        import psycopg

        if kind is None:
            try:
                self.conn.commit()
            except psycopg.Error as error:
                self._drop()
                raise _failed(self.where, error) from None
            return
        try:
            self.conn.rollback()
        except psycopg.Error:
            self._drop()
        if isinstance(exc, psycopg.Error):
            if isinstance(exc, psycopg.OperationalError):
                self._drop()
            raise _failed(self.where, exc) from None

    def _drop(self) -> None:
        _connections.pop(_store_key(self.where), None)
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - it is gone either way
            pass


# ---------------------------------------------------------------------- the schema
MIGRATIONS: list[tuple[int, str, list[str]]] = [
    (1, "curves and their trials", [
        """CREATE TABLE rbcnc_schema (
               version integer PRIMARY KEY,
               what text NOT NULL,
               applied_at timestamptz NOT NULL DEFAULT now(),
               applied_by text NOT NULL DEFAULT current_user)""",
        """CREATE TABLE rbcnc_curves (
               id bigserial PRIMARY KEY,
               name text NOT NULL UNIQUE CHECK (length(name) BETWEEN 1 AND 200),
               identity text NOT NULL UNIQUE,
               machine text NOT NULL,
               material text NOT NULL,
               section json NOT NULL,  -- json, not jsonb: the dimensions keep their order (exact round trips)
               model text NOT NULL,
               prior json,
               created_at timestamptz NOT NULL DEFAULT now(),
               created_by text NOT NULL,
               created_host text NOT NULL,
               created_role text NOT NULL DEFAULT current_user)""",
        """CREATE TABLE rbcnc_trials (
               curve_id bigint NOT NULL REFERENCES rbcnc_curves (id) ON DELETE CASCADE,
               seq integer NOT NULL CHECK (seq > 0),
               d double precision NOT NULL CHECK (d > 0 AND d < 'Infinity'),
               r double precision NOT NULL CHECK (r > 0 AND r < 'Infinity'),
               at text,
               program text,
               note text,
               force boolean NOT NULL DEFAULT false,
               recorded_at timestamptz NOT NULL DEFAULT now(),
               recorded_by text NOT NULL,
               recorded_host text NOT NULL,
               recorded_role text NOT NULL DEFAULT current_user,
               PRIMARY KEY (curve_id, seq))""",
    ]),
    (2, "each trial's run record", [
        "ALTER TABLE rbcnc_trials ADD COLUMN run_record jsonb",
        "CREATE INDEX rbcnc_trials_recorded_at ON rbcnc_trials (recorded_at)",
    ]),
    (3, "each trial's side-roll force (kN), read by a measuring machine", [
        "ALTER TABLE rbcnc_trials ADD COLUMN f_kn double precision CHECK (f_kn > 0 AND f_kn <= 10000)",
    ]),
]
LATEST = MIGRATIONS[-1][0]
_LOCK_KEY = 0x7262636E63  # "rbcnc": one upgrade at a time (an advisory lock)


def schema_version(cur) -> int:
    cur.execute("SELECT to_regclass('rbcnc_schema') IS NOT NULL")
    if not cur.fetchone()[0]:
        return 0
    cur.execute("SELECT coalesce(max(version), 0) FROM rbcnc_schema")
    return int(cur.fetchone()[0])


def upgrade(url: str, to: int = LATEST) -> tuple[int, int]:
    """Bring the store to schema version ``to`` (each version in its own transaction); (from, to)."""
    where = parse(url)
    if where.name:
        raise StoreError(f"rbcnc db upgrade takes the store, not a curve: {where.store}")
    with _Transaction(where) as cur:
        cur.execute("SELECT pg_advisory_xact_lock(%s)", (_LOCK_KEY,))
        start = schema_version(cur)
    if start > LATEST:
        raise StoreError(f"the curve store {where.store} is at schema version {start}, newer than this rbcnc "
                         f"knows ({LATEST}): upgrade rbcnc")
    for version, what, statements in MIGRATIONS:
        if version > to:
            break
        with _Transaction(where) as cur:
            cur.execute("SELECT pg_advisory_xact_lock(%s)", (_LOCK_KEY,))
            if schema_version(cur) >= version:
                continue  # another process got there first
            for statement in statements:
                cur.execute(statement)
            cur.execute("INSERT INTO rbcnc_schema (version, what) VALUES (%s, %s)", (version, what))
    return start, max(start, to)


def _ready(cur, where: Location) -> None:
    version = schema_version(cur)
    if version != LATEST:
        if version > LATEST:
            raise StoreError(f"the curve store {where.store} is at schema version {version}, newer than this rbcnc "
                             f"knows ({LATEST}): upgrade rbcnc")
        raise StoreError(f"the curve store {where.store} is at schema version {version}, this rbcnc needs {LATEST}: "
                         f"run rbcnc db upgrade {where.store}")


# ---------------------------------------------------------------------- curves
def _identity_text(machine: str, material: str, section: dict) -> str:
    return json.dumps(identity(machine, material, section), separators=(",", ":"))


def _curve(row, trials, where: Location, max_feed: float | None) -> Curve:
    _, machine, material, section, model, prior = row
    doc = {"rbcnc-curve": FORMAT, "machine": machine, "material": material, "section": section, "model": model,
           "trials": [{"d": d, "R": r, **{k: v for k, v in (("at", at), ("program", program), ("note", note), ("F", f))
                                          if v is not None}, **({"force": True} if force else {})}
                      for d, r, at, program, note, force, f in trials]}
    if prior is not None:
        doc["prior"] = prior
    return curve_from_doc(doc, where.shown, max_feed)


_CURVE_COLUMNS = "id, machine, material, section, model, prior"
_TRIAL_COLUMNS = "d, r, at, program, note, force, f_kn"


_found: dict[str, tuple] = {}  # what find() fetched, for the read() that follows it (one round of queries per run)


def find(url: str, machine: str, material: str, section: dict) -> str | None:
    """The store's curve for this machine, material and section (its URL#NAME), if there is one."""
    where = parse(url)
    with _Transaction(where) as cur:
        _ready(cur, where)
        cur.execute(f"SELECT name, {_CURVE_COLUMNS} FROM rbcnc_curves WHERE identity = %s",
                    (_identity_text(machine, material, section),))
        row = cur.fetchone()
        if row is None:
            return None
        cur.execute(f"SELECT {_TRIAL_COLUMNS} FROM rbcnc_trials WHERE curve_id = %s ORDER BY seq", (row[1],))
        trials = cur.fetchall()
    ref = where.curve(row[0]).shown
    _found[ref] = (row[1:], trials)
    return ref


def _named(ref: str) -> Location:
    where = parse(ref)
    if not where.name:
        raise StoreError(f"name the curve in the store: {where.store}#NAME")
    return where


def read(ref: str, max_feed: float | None = None) -> Curve:
    where = _named(ref)
    fetched = _found.pop(where.shown, None)
    if fetched is not None:
        return _curve(fetched[0], fetched[1], where, max_feed)
    with _Transaction(where) as cur:
        row, trials = _fetch(cur, where)
    return _curve(row, trials, where, max_feed)


def _fetch(cur, where: Location, lock: bool = False) -> tuple:
    """The named curve's row and its trials (``lock``: the row locked until the transaction ends)."""
    _ready(cur, where)
    cur.execute(f"SELECT {_CURVE_COLUMNS} FROM rbcnc_curves WHERE name = %s" + (" FOR UPDATE" if lock else ""),
                (where.name,))
    row = cur.fetchone()
    if row is None:
        raise NoSuchCurve(f"curve {where.name} is not in the store {where.store}")
    cur.execute(f"SELECT {_TRIAL_COLUMNS} FROM rbcnc_trials WHERE curve_id = %s ORDER BY seq", (row[0],))
    return row, cur.fetchall()


def _who() -> tuple[str, str]:
    try:
        user = getpass.getuser()
    except Exception:  # noqa: BLE001 - no login name (a container): the role still says who
        user = "unknown"
    return user, socket.gethostname()


def create(ref: str, curve: Curve) -> None:
    """A new curve (with the trials it holds, as a push does); an existing name or identity is refused."""
    where = _named(ref)
    user, host = _who()
    with _Transaction(where) as cur:
        _ready(cur, where)
        cur.execute("SELECT name FROM rbcnc_curves WHERE name = %s OR identity = %s",
                    (where.name, _identity_text(curve.machine, curve.material, curve.section)))
        taken = cur.fetchone()
        if taken is not None:
            if taken[0] == where.name:
                raise StoreError(f"{where.shown} already exists: rbcnc never replaces a curve (use another name)")
            raise StoreError(f"the store already holds the curve of this machine, material and section: "
                             f"{where.curve(taken[0]).shown}")
        cur.execute("INSERT INTO rbcnc_curves (name, identity, machine, material, section, model, prior, created_by, "
                    "created_host) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s) RETURNING id",
                    (where.name, _identity_text(curve.machine, curve.material, curve.section), curve.machine,
                     curve.material, json.dumps(curve.section), curve.model,
                     None if curve.prior_data is None else json.dumps(curve.prior_data), user, host))
        curve_id = cur.fetchone()[0]
        for seq, trial in enumerate(curve.trials, 1):
            _insert_trial(cur, curve_id, seq, trial, user, host, None)


def _insert_trial(cur, curve_id: int, seq: int, trial: Trial, user: str, host: str, run: dict | None) -> None:
    cur.execute("INSERT INTO rbcnc_trials (curve_id, seq, d, r, at, program, note, force, f_kn, recorded_by, "
                "recorded_host, run_record) VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
                (curve_id, seq, trial.d, trial.R, trial.at, trial.program, trial.note, trial.force, trial.F, user, host,
                 None if run is None else json.dumps(run)))


def record(ref: str, trial: Trial, expect: tuple | None = None, run: dict | None = None, key: str | None = None,
           replace_earlier: bool = False) -> tuple[Curve, Trial | None]:
    """Add one measured bend: one transaction, the curve's row locked, whole or not at all; a
    measurement already there (``key``, as curves.record_once) refused or, asked, replaced."""
    where = _named(ref)
    user, host = _who()
    with _Transaction(where) as cur:
        row, trials = _fetch(cur, where, lock=True)
        curve = _curve(row, trials, where, None)
        if expect is not None and curve.key() != expect:
            raise StoreError(f"{where.shown} belongs to {describe(curve)}, not to this program's machine, material "
                             "and section")
        earlier = None if key is None else measured_as(curve.trials, key)
        if earlier is not None and not replace_earlier:
            raise already_recorded(where.shown, earlier, curve.trials[earlier])
        if earlier is None:
            _insert_trial(cur, row[0], len(trials) + 1, trial, user, host, run)
            curve.trials.append(trial)
            return curve, None
        cur.execute("UPDATE rbcnc_trials SET d = %s, r = %s, at = %s, program = %s, note = %s, force = %s, f_kn = %s, "
                    "recorded_by = %s, recorded_host = %s, run_record = %s, recorded_at = now() WHERE curve_id = %s AND seq = %s",
                    (trial.d, trial.R, trial.at, trial.program, trial.note, trial.force, trial.F, user, host,
                     None if run is None else json.dumps(run), row[0], earlier + 1))
    replaced, curve.trials[earlier] = curve.trials[earlier], trial
    return curve, replaced


def history(ref: str) -> list[dict[str, Any]]:
    """Every trial of the curve with who recorded it, where and when, oldest first."""
    where = _named(ref)
    with _Transaction(where) as cur:
        _ready(cur, where)
        cur.execute("SELECT t.seq, t.d, t.r, t.at, t.program, t.note, t.force, t.recorded_at, t.recorded_by, "
                    "t.recorded_host, t.recorded_role, t.run_record FROM rbcnc_trials t JOIN rbcnc_curves c "
                    "ON c.id = t.curve_id WHERE c.name = %s ORDER BY t.seq", (where.name,))
        rows = cur.fetchall()
        if not rows:
            cur.execute("SELECT 1 FROM rbcnc_curves WHERE name = %s", (where.name,))
            if cur.fetchone() is None:
                raise NoSuchCurve(f"curve {where.name} is not in the store {where.store}")
    keys = ("seq", "d", "R", "at", "program", "note", "force", "recorded_at", "user", "host", "role", "run_record")
    found = []
    for row in rows:
        item = dict(zip(keys, row))
        item["recorded_at"] = item["recorded_at"].isoformat(timespec="seconds")
        found.append(item)
    return found


def names(url: str) -> list[str]:
    where = parse(url)
    with _Transaction(where) as cur:
        _ready(cur, where)
        cur.execute("SELECT name FROM rbcnc_curves ORDER BY name")
        return [row[0] for row in cur.fetchall()]


def revision(url: str) -> tuple:
    """What changes whenever a curve of the store changes (one query)."""
    where = parse(url)
    with _Transaction(where) as cur:
        cur.execute("SELECT (SELECT count(*) FROM rbcnc_curves), (SELECT count(*) FROM rbcnc_trials), "
                    "(SELECT max(recorded_at) FROM rbcnc_trials)")
        return tuple(cur.fetchone())
