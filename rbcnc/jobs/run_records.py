"""Run records: what was bent, written by every run, read by ``record``.

Every ``rbcnc run`` — on the simulated machine or on the drives — appends one
JSON line to ``PROGRAM.runs.jsonl`` beside the program (whole and fsynced; a
line a crash cut short is ended first): the program's SHA-256 and canon SHA-256, the machine, material and
section, the curve it compiled with (path, SHA-256, number of trials) and, per
bent segment, its line, kind, target radius and the side-roll feed that was
commanded.  ``rbcnc record PROG --radius R`` takes the feed from the latest
record of the program (or ``--run FILE``) — never from a fresh compile, which
would give another feed as soon as the curve has learnt — and refuses when the
program has changed since it was run.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import os
from dataclasses import dataclass
from typing import Any

from rbcnc.interp.compile import Compiled

FORMAT = 1
MAX_BYTES = 16 * 1024 * 1024


class RunRecordError(ValueError):
    """A run record that cannot be used (the message says why and what to do)."""


def path_for(program: str) -> str:
    return os.path.splitext(os.path.abspath(program))[0] + ".runs.jsonl"


def _sha256(path: str) -> str | None:
    """The SHA-256 of a program or curve file (None: unreadable, or larger than a part program)."""
    from rbcnc.interp.compile import read_program

    try:
        return hashlib.sha256(read_program(path)).hexdigest()
    except OSError:
        return None


def build(compiled: Compiled, where: str, physics: str | None = None, journal: str | None = None,
          applied: list | None = None, measured: list | None = None) -> dict[str, Any]:
    """The record of a run of ``compiled`` (``where``: "sim" or the link's URL); ``applied``: what the
    force loop did (forming.control.Applied), so that each segment's feed is the one its last pass was
    bent at, with the force read there."""
    from rbcnc.forming.curve import material_data
    from rbcnc.machine.link.journal import canon_digest

    setup = compiled.setup
    if setup is None:
        raise RunRecordError(f"{compiled.path} did not compile: nothing was run")
    curve = compiled.curve
    curve_data = None
    if curve is not None and curve.path is not None:
        from rbcnc.store.curves import is_database

        where = curve.path if is_database(curve.path) else os.path.abspath(curve.path)
        curve_data = {"path": where, "sha256": None if is_database(curve.path) else _sha256(curve.path),
                      "trials": len(curve.model.trials)}
    material = setup.material.name if setup.material is not None else None
    section = setup.section.to_json() if setup.section is not None else None
    return {
        "rbcnc_run": FORMAT,
        "when": datetime.datetime.now(datetime.UTC).isoformat(timespec="microseconds"),  # names the part: unique
        "program": os.path.abspath(compiled.path),
        "sha256": _sha256(compiled.path),
        "canon_sha256": canon_digest(compiled.ops),
        "where": where,
        "physics": physics,
        "journal": journal,
        "machine": setup.machine.name,
        "material": material,
        "section": section,
        "material_data": material_data(setup.material) if setup.material is not None else None,
        "curve": curve_data,
        **_loop(compiled, applied or [], measured or []),
    }


def with_loop(record: dict[str, Any], compiled: Compiled, applied: list, measured: list | None = None) -> dict[str, Any]:
    """``record`` (built before a linked run) with what the force loop did in it: each segment's feed as sent,
    and the radii measured after passes."""
    return {**record, **_loop(compiled, applied, measured or [])} if applied else record


def _loop(compiled: Compiled, applied: list, measured: list) -> dict[str, Any]:
    """The record's segments (with the feed each was bent at), the loop's corrections and the measured passes."""
    from rbcnc.forming.control import last_by_line

    sent = last_by_line(applied)
    section = compiled.setup.section if compiled.setup is not None else None
    return {"segments": [_segment(s, sent.get(s.line), section) for s in compiled.segments],
            "loop": [a.to_json() for a in applied], "measured": [m.to_json() for m in measured]}


def _segment(segment, applied, section=None) -> dict[str, Any]:
    row = {"line": segment.line, "kind": segment.kind, "target_radius": segment.target_radius, "feed": segment.feed,
           "passes": segment.passes, "from": segment.start, "to": segment.end}
    figure = getattr(segment, "figure", None)
    if figure is not None and figure.on_face and section is not None and segment.target_radius:
        # the program gives this bend on a face (RADIUS): a radius measured there is the centre line's less this
        row["face"] = figure.face.lower()
        row["face_target_radius"] = figure.radius
        row["face_shift"] = section.to_neutral(figure.face, 0.0)
    if applied is not None and segment.feed is not None:
        row["planned_feed"] = segment.feed
        row["feed"] = applied.correction.feed
        if applied.force_after is not None:
            row["force_N"] = round(applied.force_after, 1)
    return row


def append(program: str, record: dict[str, Any]) -> str:
    """Append ``record`` to the program's run records (whole, fsynced); returns the file."""
    from rbcnc.machine.link.journal import append_line

    path = path_for(program)
    append_line(path, (json.dumps(record, sort_keys=True) + "\n").encode())
    return path


@dataclass(frozen=True, slots=True)
class Bent:
    """A segment as the run record says it was bent."""

    line: int
    kind: str
    target_radius: float
    feed: float
    force: float | None = None  # N read at rest at the feed (a measuring machine's run)
    face: str = "centre"  # the face the program gave the bend on (RADIUS), where the operator measures it
    face_shift: float = 0.0  # mm from a radius on that face to the centre line's


def latest(program: str, run_file: str | None = None) -> dict[str, Any]:
    """The latest run record of ``program`` (from ``run_file``, default PROGRAM.runs.jsonl),
    refused when the program has changed since."""
    path = run_file or path_for(program)
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise RunRecordError(f"{program} has no run record ({path} does not exist): run it first "
                             "(rbcnc run, or run --link), then record what it bent") from None
    except OSError as exc:
        raise RunRecordError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_BYTES:
        raise RunRecordError(f"{path}: larger than {MAX_BYTES} bytes: not a run record file")
    want = os.path.abspath(program)
    found = None
    for number, line in enumerate(data.splitlines(), 1):
        try:
            record = json.loads(line)
        except ValueError:
            continue  # a line cut short by a crash: the ones before it stand
        if not isinstance(record, dict) or record.get("rbcnc_run") != FORMAT:
            raise RunRecordError(f"{path}:{number}: not an rbcnc run record")
        if record.get("program") == want:
            found = record
    if found is None:
        raise RunRecordError(f"{path} holds no run of {program}")
    if found.get("sha256") != _sha256(program):
        raise RunRecordError(f"{program} has changed since its last run ({found.get('when')}): the feeds that run "
                             "bent are not this program's; run it again, then record")
    return found


def bent_segments(record: dict[str, Any]) -> list[Bent]:
    """The G72 segments with a radius that the record says were bent, validated."""
    found = []
    for item in record.get("segments") or []:
        if not isinstance(item, dict) or item.get("kind") != "G72":
            continue
        line, target, feed = item.get("line"), item.get("target_radius"), item.get("feed")
        if not isinstance(line, int) or not isinstance(target, (int, float)) or not target > 0:
            continue
        if not isinstance(feed, (int, float)) or not math.isfinite(feed) or not feed > 0:
            raise RunRecordError(f"the run record's segment at line {line} has no usable feed")
        face, shift = item.get("face"), item.get("face_shift")
        if face not in ("inner", "outer") or not isinstance(shift, (int, float)) or isinstance(shift, bool) \
                or not math.isfinite(shift) or abs(shift) > 1000:
            face, shift = "centre", 0.0
        found.append(Bent(line, "G72", float(target), float(feed), usable_force(item.get("force_N")), face,
                          float(shift)))
    return found


def usable_force(value: Any) -> float | None:
    """A record's force (N), when it is one: a finite positive number (a hand-edited record may hold anything)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and 0 < value <= 1e7:
        return float(value)
    return None
