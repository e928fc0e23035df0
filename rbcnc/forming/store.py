"""Curve files and the curve store.

A curve file is the YAML document of forming.md, readable and diffable: one
trial a line.  Writing is atomic (a temporary file in the same folder, fsync,
rename, fsync of the folder) and every read-modify-write holds a file lock
(filelock), so processes recording at once lose nothing and a writer killed
half-way leaves the last good file.  Nothing is written until the new content
has been built and checked.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import re
from dataclasses import replace

from rbcnc.atomicfile import write_atomic

from .curve import ALIASES, DEFAULT_MODEL, MODELS, Curve, Trial, fit_powerlaw, identity
from .materials import FormingError

FORMAT = 1
LOCK_TIMEOUT = 60.0  # s
MAX_CURVE_BYTES = 16 * 1024 * 1024
KEYS = ("rbcnc-curve", "machine", "material", "section", "model", "prior", "n_trials", "trials_sha256", "trials", "fit")
TRIAL_KEYS = ("d", "R", "at", "program", "note", "force", "F")


class CurveFileError(FormingError):
    """A curve file that cannot be used; the message names the file and where."""


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).strftime("%Y-%m-%dT%H:%M:%SZ")


def _number(value, where: str, path: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        kind = "text" if isinstance(value, str) else type(value).__name__  # never the content itself
        raise CurveFileError(f"{path}: {where} must be a number (finite), not {kind if not isinstance(value, float) else value}")
    if positive and not value > 0:
        raise CurveFileError(f"{path}: {where} must be positive, not {value:g}")
    return float(value)


def trials_digest(trials) -> str:
    """SHA-256 of the trials as recorded: a file cut short or edited shows."""
    import hashlib
    import json

    rows = [[float(round(t.d, 6)), float(round(t.R, 6)), t.at, t.program, t.note] + ([True] if t.force else [])
            + ([{"F": float(round(t.F, 4))}] if t.F is not None else []) for t in trials]  # as the file holds them
    return hashlib.sha256(json.dumps(rows, separators=(",", ":")).encode()).hexdigest()


MAX_FORCE_KN = 10_000.0  # a side-roll force past this is no reading of a profile bending machine


def _force(value, index: int, path: str) -> float | None:
    if value is None:
        return None
    force = _number(value, f"trial {index} F", path, positive=True)
    if force > MAX_FORCE_KN:
        raise CurveFileError(f"{path}: trial {index} F={force:g} kN is no side-roll force (at most {MAX_FORCE_KN:g})")
    return force


def _flag(value, where: str, path: str) -> bool:
    if not isinstance(value, bool):
        raise CurveFileError(f"{path}: {where} must be true or false")
    return value


def parse_curve(text: str | bytes, path: str = "<curve>", max_feed: float | None = None) -> Curve:
    """A curve file's document, validated (``max_feed``: the machine's side-roll travel, when known)."""
    from rbcnc.safeyaml import YamlError, load

    try:
        doc = load(text, path, MAX_CURVE_BYTES)
    except YamlError as exc:
        raise CurveFileError(f"{exc}; is the file truncated?" if "not valid YAML" in str(exc) else str(exc)) from None
    if not isinstance(doc, dict):
        raise CurveFileError(f"{path}: a curve file is a YAML mapping (is it empty or truncated?)")
    return curve_from_doc(doc, path, max_feed)


def curve_from_doc(doc: dict, path: str = "<curve>", max_feed: float | None = None) -> Curve:
    """A curve document (a file's, or a database store's rows), validated."""
    from rbcnc.safeyaml import unknown_keys

    if doc.get("rbcnc-curve") != FORMAT:
        raise CurveFileError(f"{path}: field 'rbcnc-curve' must be {FORMAT} (the curve format version)")
    problem = unknown_keys(doc, KEYS, "")
    if problem:
        raise CurveFileError(f"{path}: {problem}")
    for key in ("machine", "material"):
        value = doc.get(key)
        if not isinstance(value, (str, int)) or not str(value).strip() or len(str(value)) > 64:
            raise CurveFileError(f"{path}: field '{key}' is missing or not a short name")
    section = doc.get("section")
    if not isinstance(section, dict) or "kind" not in section:
        raise CurveFileError(f"{path}: field 'section' must be a mapping with 'kind' and dimensions")
    dims: dict[str, str | float] = {"kind": str(section["kind"]).upper()}
    for key, value in section.items():
        if key != "kind":
            dims[str(key).upper()] = _number(value, f"section.{key}", path)
    model = doc.get("model", DEFAULT_MODEL)
    if model not in MODELS and model not in ALIASES:
        raise CurveFileError(f"{path}: field 'model' must be one of {', '.join(MODELS)}, not {model!r}")
    rows = doc.get("trials") or []
    if not isinstance(rows, list):
        raise CurveFileError(f"{path}: field 'trials' must be a list")
    trials = []
    for index, row in enumerate(rows, 1):
        if not isinstance(row, dict) or "d" not in row or "R" not in row:
            raise CurveFileError(f"{path}: trial {index} needs d and R")
        problem = unknown_keys(row, TRIAL_KEYS, f"trials[{index}]")
        if problem:
            raise CurveFileError(f"{path}: {problem}")
        if max_feed is not None and _number(row["d"], f"trial {index} d", path) > max_feed + 1e-9:
            raise CurveFileError(f"{path}: trial {index} d={row['d']:g} is past the machine's side-roll travel "
                                 f"({max_feed:g} mm): not a bend this machine made")
        at = row.get("at")
        if isinstance(at, (_dt.datetime, _dt.date)):
            at = at.strftime("%Y-%m-%dT%H:%M:%SZ") if isinstance(at, _dt.datetime) else at.isoformat()
        trials.append(
            Trial(
                _number(row["d"], f"trial {index} d", path),
                _number(row["R"], f"trial {index} R", path),
                None if at is None else str(at),
                None if row.get("program") is None else str(row["program"]),
                None if row.get("note") is None else str(row["note"]),
                _flag(row.get("force", False), f"trial {index} force", path),
                _force(row.get("F"), index, path),
            )
        )
    prior = doc.get("prior")
    prior_data = None
    if prior is not None:
        if not isinstance(prior, dict):
            raise CurveFileError(f"{path}: field 'prior' must be a mapping")
        prior_data = {k: _number(prior[k], f"prior.{k}", path, positive=k != "hardening_mpa") for k in ("modulus_mpa", "yield_mpa", "hardening_mpa") if k in prior}
    if "n_trials" in doc or "trials_sha256" in doc:
        count = doc.get("n_trials")
        if count != len(trials):
            raise CurveFileError(f"{path}: the file says it holds {_plain_count(count)} trials but {len(trials)} were read: "
                                 "it was cut short or edited; restore it from a copy (nothing was changed)")
        if doc.get("trials_sha256") != trials_digest(trials):
            raise CurveFileError(f"{path}: the trials do not match their checksum (trials_sha256): the file was cut "
                                 "short or edited by hand; restore it, or delete the n_trials and trials_sha256 lines "
                                 "to accept the edit")
    return Curve(str(doc["machine"]), str(doc["material"]), dims, model, trials, prior_data)


def _plain_count(value) -> str:
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else "a number of"


def _flow(value: dict) -> str:
    import yaml

    tidy = {k: int(v) if isinstance(v, float) and v.is_integer() and abs(v) < 1e15 else v for k, v in value.items()}
    return yaml.safe_dump(tidy, default_flow_style=True, sort_keys=False, width=10_000).strip()


def render_curve(curve: Curve) -> str:
    """The curve as its YAML document (one trial a line, the fit recomputed)."""
    import yaml

    head = {"rbcnc-curve": FORMAT, "machine": curve.machine, "material": curve.material}
    lines = [yaml.safe_dump(head, sort_keys=False, width=10_000).rstrip()]
    lines.append(f"section: {_flow(curve.section)}")
    lines.append(f"model: {curve.model}")
    if curve.prior_data:
        lines.append(f"prior: {_flow(curve.prior_data)}")
    lines.append(f"n_trials: {len(curve.trials)}")
    lines.append(f"trials_sha256: {trials_digest(curve.trials)}")
    if curve.trials:
        lines.append("trials:")
        lines.extend(f"  - {_flow(t.to_yaml())}" for t in curve.trials)
    else:
        lines.append("trials: []")
    fit = fit_powerlaw(curve.trials)
    if fit is not None:
        lines.append(f"fit: {_flow(fit.to_yaml())}")
    return "\n".join(lines) + "\n"


DATABASE_SCHEMES = ("postgresql://", "postgres://")


def is_database(where: str | None) -> bool:
    """``where`` names the PostgreSQL store (``postgresql://…``) rather than a file or folder."""
    return isinstance(where, str) and where.startswith(DATABASE_SCHEMES)


def read_curve(path: str, max_feed: float | None = None) -> Curve:
    if is_database(path):
        from . import pgstore

        return pgstore.read(path, max_feed)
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
        from . import pgstore

        return pgstore.create(path, curve)
    text = render_curve(curve)
    parse_curve(text, path)  # what is written must read back
    with _lock(path):
        if os.path.exists(path) and not overwrite:
            raise CurveFileError(f"{path} already exists: {_what_is_there(path)}; rbcnc never overwrites a file "
                                 "it did not make now (use another name, or remove it yourself)")
        write_atomic(path, text)


class DamagedStore(CurveFileError):
    """A curve in the store cannot be read, or two curves claim one identity."""


class AlreadyRecorded(CurveFileError):
    """This part's measurement is in the curve already (one part, one trial)."""


def measured_as(trials, key: str) -> int | None:
    """The index of the trial that measures ``key`` (``run WHEN, line N``: its note begins so), or None."""
    for index, trial in enumerate(trials):
        note = trial.note or ""
        if note == key or note.startswith(key + ":"):
            return index
    return None


def already_recorded(path: str, index: int, trial: Trial) -> AlreadyRecorded:
    return AlreadyRecorded(f"{path}: this part is recorded already: trial {index + 1}, R {trial.R:.2f} mm at d "
                           f"{trial.d:.3f} mm, recorded {trial.at or 'at an unknown time'} ({trial.note}); a part is "
                           "measured once — to correct that value, record again with --replace")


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
        from . import pgstore

        return pgstore.record(path, trial, expect, run, key, replace_earlier)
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


def describe(curve: Curve) -> str:
    dims = " ".join(f"{k}={v:g}" for k, v in curve.section.items() if k != "kind")
    return f"machine {curve.machine}, material {curve.material}, section {curve.section.get('kind')} {dims}"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-")


def store_name(machine: str, material: str, section: dict) -> str:
    dims = "-".join(f"{k}{v:g}" for k, v in section.items() if k != "kind")
    return f"{_slug(machine)}_{_slug(material)}_{_slug(str(section.get('kind')))}-{_slug(dims)}.yaml"


def store_curve(store: str, machine: str, material: str, section: dict) -> str:
    """Where the store keeps a new curve of this machine, material and section."""
    name = store_name(machine, material, section)
    if is_database(store):
        from . import pgstore

        return pgstore.parse(store).curve(name.removesuffix(".yaml")).shown
    return os.path.join(store, name)


def find_in_store(folder: str, machine: str, material: str, section: dict) -> str | None:
    """The store's curve for this machine, material and section, if there is one."""
    if is_database(folder):
        from . import pgstore

        return pgstore.find(folder, machine, material, section)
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
