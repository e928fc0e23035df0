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
import tempfile
from dataclasses import replace

from .curve import MODELS, Curve, Trial, fit_powerlaw, identity
from .materials import FormingError

FORMAT = 1
LOCK_TIMEOUT = 60.0  # s


class CurveFileError(FormingError):
    """A curve file that cannot be used; the message names the file and where."""


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).strftime("%Y-%m-%dT%H:%M:%SZ")


def _number(value, where: str, path: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CurveFileError(f"{path}: {where} must be a number, not {value!r}")
    if positive and not value > 0:
        raise CurveFileError(f"{path}: {where} must be positive, not {value:g}")
    return float(value)


def parse_curve(text: str, path: str = "<curve>") -> Curve:
    import yaml

    try:
        doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        raise CurveFileError(f"{path}{where}: not valid YAML ({getattr(exc, 'problem', None) or exc}); is the file truncated?") from None
    if not isinstance(doc, dict):
        raise CurveFileError(f"{path}: a curve file is a YAML mapping (is it empty or truncated?)")
    if doc.get("rbcnc-curve") != FORMAT:
        raise CurveFileError(f"{path}: field 'rbcnc-curve' must be {FORMAT} (the curve format version)")
    for key in ("machine", "material"):
        if not isinstance(doc.get(key), (str, int)) or not str(doc.get(key)).strip():
            raise CurveFileError(f"{path}: field '{key}' is missing")
    section = doc.get("section")
    if not isinstance(section, dict) or "kind" not in section:
        raise CurveFileError(f"{path}: field 'section' must be a mapping with 'kind' and dimensions")
    dims = {"kind": str(section["kind"]).upper()}
    for key, value in section.items():
        if key != "kind":
            dims[str(key).upper()] = _number(value, f"section.{key}", path)
    model = doc.get("model", "default")
    if model not in MODELS:
        raise CurveFileError(f"{path}: field 'model' must be one of {', '.join(MODELS)}, not {model!r}")
    rows = doc.get("trials") or []
    if not isinstance(rows, list):
        raise CurveFileError(f"{path}: field 'trials' must be a list")
    trials = []
    for index, row in enumerate(rows, 1):
        if not isinstance(row, dict) or "d" not in row or "R" not in row:
            raise CurveFileError(f"{path}: trial {index} needs d and R")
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
            )
        )
    prior = doc.get("prior")
    prior_data = None
    if prior is not None:
        if not isinstance(prior, dict):
            raise CurveFileError(f"{path}: field 'prior' must be a mapping")
        prior_data = {k: _number(prior[k], f"prior.{k}", path, positive=k != "hardening_mpa") for k in ("modulus_mpa", "yield_mpa", "hardening_mpa") if k in prior}
    return Curve(str(doc["machine"]), str(doc["material"]), dims, model, trials, prior_data)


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
    if curve.trials:
        lines.append("trials:")
        lines.extend(f"  - {_flow(t.to_yaml())}" for t in curve.trials)
    else:
        lines.append("trials: []")
    fit = fit_powerlaw(curve.trials)
    if fit is not None:
        lines.append(f"fit: {_flow(fit.to_yaml())}")
    return "\n".join(lines) + "\n"


def read_curve(path: str) -> Curve:
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
    except FileNotFoundError:
        raise CurveFileError(f"curve file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CurveFileError(f"{path}: cannot be read: {exc}") from None
    return parse_curve(text, path)


def write_atomic(path: str, text: str) -> None:
    """Replace ``path`` with ``text``: all of it or, if anything fails, none of it."""
    folder = os.path.dirname(os.path.abspath(path))
    handle = tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=folder, prefix=".~", suffix=".tmp", delete=False)
    try:
        with handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(handle.name, path)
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


def _lock(path: str):
    from filelock import FileLock

    return FileLock(os.path.abspath(path) + ".lock", timeout=LOCK_TIMEOUT)


def create_curve(path: str, curve: Curve, overwrite: bool = False) -> None:
    text = render_curve(curve)
    parse_curve(text, path)  # what is written must read back
    with _lock(path):
        if os.path.exists(path) and not overwrite:
            raise CurveFileError(f"{path} already exists; it holds trials that would be lost (use another name)")
        write_atomic(path, text)


def record_trial(path: str, trial: Trial, expect: tuple | None = None) -> Curve:
    """Add one measured bend to the curve at ``path`` (locked read-modify-write)."""
    if not trial.d > 0 or not trial.R > 0 or not math.isfinite(trial.d) or not math.isfinite(trial.R):
        raise FormingError(f"a trial needs a positive feed and radius, not d={trial.d:g} R={trial.R:g}")
    with _lock(path):
        curve = read_curve(path)
        if expect is not None and curve.key() != expect:
            raise CurveFileError(f"{path} belongs to {describe(curve)}, not to this program's machine, material and section")
        updated = replace(curve, trials=curve.trials + [trial])
        text = render_curve(updated)
        parse_curve(text, path)
        write_atomic(path, text)
    return updated


def describe(curve: Curve) -> str:
    dims = " ".join(f"{k}={v:g}" for k, v in curve.section.items() if k != "kind")
    return f"machine {curve.machine}, material {curve.material}, section {curve.section.get('kind')} {dims}"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-")


def store_name(machine: str, material: str, section: dict) -> str:
    dims = "-".join(f"{k}{v:g}" for k, v in section.items() if k != "kind")
    return f"{_slug(machine)}_{_slug(material)}_{_slug(str(section.get('kind')))}-{_slug(dims)}.yaml"


def find_in_store(folder: str, machine: str, material: str, section: dict) -> str | None:
    """The store's curve for this machine, material and section, if there is one."""
    if not os.path.isdir(folder):
        return None
    named = os.path.join(folder, store_name(machine, material, section))
    want = identity(machine, material, section)
    if os.path.isfile(named):
        return named
    for name in sorted(os.listdir(folder)):
        if not name.endswith((".yaml", ".yml")) or name.startswith(".~"):
            continue
        candidate = os.path.join(folder, name)
        try:
            if read_curve(candidate).key() == want:
                return candidate
        except FormingError:
            continue
    return None
