"""The curve document (forming.md): its format version, its keys, how it is validated and written.

A curve file is this YAML document, readable and diffable: one trial a line; the PostgreSQL store
builds the same document from its rows, so both stores validate through :func:`curve_from_doc`.
"""

from __future__ import annotations

import datetime as _dt
import math

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import ALIASES, DEFAULT_MODEL, MODELS, Curve, fit_powerlaw
from rbcnc.forming.materials import FormingError

FORMAT = 1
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
    from rbcnc.files.safeyaml import YamlError, load

    try:
        doc = load(text, path, MAX_CURVE_BYTES)
    except YamlError as exc:
        raise CurveFileError(f"{exc}; is the file truncated?" if "not valid YAML" in str(exc) else str(exc)) from None
    if not isinstance(doc, dict):
        raise CurveFileError(f"{path}: a curve file is a YAML mapping (is it empty or truncated?)")
    return curve_from_doc(doc, path, max_feed)


def curve_from_doc(doc: dict, path: str = "<curve>", max_feed: float | None = None) -> Curve:
    """A curve document (a file's, or a database store's rows), validated."""
    from rbcnc.files.safeyaml import unknown_keys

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


def describe(curve: Curve) -> str:
    dims = " ".join(f"{k}={v:g}" for k, v in curve.section.items() if k != "kind")
    return f"machine {curve.machine}, material {curve.material}, section {curve.section.get('kind')} {dims}"
