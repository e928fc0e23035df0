"""What `rbcnc run`, `dry-run`, `verify` and `record` do: compile, execute on
the simulated machine, judge the formed part, and close the adaptive loop.
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
from dataclasses import dataclass, field, replace
from typing import Any

from rbcnc.canon import printed
from rbcnc.interp.compile import Compiled, compile_file
from rbcnc.interp.interpreter import Options
from rbcnc.machine.sim import SimResult, SimulatedMachine, Workpiece


@dataclass(slots=True)
class SegmentResult:
    line: int
    kind: str
    target_radius: float
    radius: float | None  # None: straight (no measurable curvature)
    error_pct: float | None
    ok: bool
    start: float
    end: float
    feed: float | None
    sweep_deg: float = 0.0  # how far the formed segment turns
    chord: float = 0.0  # between its ends
    rise: float = 0.0  # its height over the chord (sagitta)
    face: str = "CENTRE"  # the face the program gave this bend on (RADIUS): the figures below are that face's
    face_target: float | None = None  # the radius the program wrote, on that face
    face_radius: float | None = None  # the formed radius on that face
    target_chord: float | None = None  # G72 C: the chord and rise asked for, on that face
    target_rise: float | None = None
    face_chord: float | None = None  # the formed chord and rise on that face
    face_rise: float | None = None
    chord_error_pct: float | None = None
    rise_error_pct: float | None = None

    def to_json(self, inch: bool = False) -> dict[str, Any]:
        """Lengths in the program's unit (``unit`` says which); the feed in mm along the guide."""
        scale = 1 / 25.4 if inch else 1.0

        def shown(value: float | None) -> float | None:
            return None if value is None else value * scale

        return {
            "line": self.line,
            "kind": self.kind,
            "target_radius": shown(self.target_radius),
            "radius": shown(self.radius),
            "error_pct": self.error_pct,
            "ok": self.ok,
            "from": shown(self.start),
            "to": shown(self.end),
            "sweep_deg": self.sweep_deg,
            "chord": shown(self.chord),
            "rise": shown(self.rise),
            "unit": "in" if inch else "mm",
            "feed_mm": self.feed,
            "face": self.face.lower(),
            "face_target_radius": shown(self.face_target),
            "face_radius": shown(self.face_radius),
            "target_chord": shown(self.target_chord),
            "target_rise": shown(self.target_rise),
            "face_chord": shown(self.face_chord),
            "face_rise": shown(self.face_rise),
            "chord_error_pct": self.chord_error_pct,
            "rise_error_pct": self.rise_error_pct,
        }


@dataclass(slots=True)
class RunOutcome:
    compiled: Compiled
    sim: SimResult | None = None
    segments: list[SegmentResult] = field(default_factory=list)
    tolerance: float = 1.0
    yield_factor: float = 1.0
    physics: str = "plant"
    stretches: list[dict[str, Any]] = field(default_factory=list)  # the whole part in order (whole_part)

    @property
    def inch(self) -> bool:
        """The program is written in inches (G20 when its STOCK was given)."""
        setup = self.compiled.setup
        return setup is not None and setup.inch

    @property
    def ok(self) -> bool:
        return self.sim is not None and self.sim.problem is None and all(s.ok for s in self.segments)

    def straight_edges(self) -> tuple[float, float] | None:
        if self.sim is None or self.sim.part is None:
            return None
        return self.sim.part.straight_edges()

    def to_json(self, with_ok: bool = False) -> dict:
        edges = self.straight_edges()
        inch = self.inch
        scale = 1 / 25.4 if inch else 1.0
        part = self.sim.part.measures() if self.sim is not None and self.sim.part is not None else None
        if part is not None:
            part = {key: (value * scale if key not in ("sweep_deg",) and value is not None else value)
                    for key, value in part.items()}
        data: dict[str, Any] = {
            "unit": "in" if inch else "mm",
            "physics": self.physics,
            "cycle_time_s": self.sim.cycle_time if self.sim else None,
            "segments": [s.to_json(inch) for s in self.segments],
            "stretches": [{key: (value * scale if key in ("from", "to", "length") else value)
                           for key, value in stretch.items()} for stretch in self.stretches],
            "part": part,
            "straight_edges": {"leading": edges[0] * scale, "trailing": edges[1] * scale} if edges else None,
            "tolerance_pct": self.tolerance,
            "loop": [a.to_json() for a in self.sim.applied] if self.sim is not None else [],
            "values": printed(self.compiled.ops),  # what the program's DEBUG and PRINT comments gave
        }
        if self.sim is not None and self.sim.problem is not None:
            failed = self.sim.failed_op
            data["stopped"] = {"line": failed.line if failed is not None else None, "code": self.sim.problem.code, "message": self.sim.problem.message}
        if with_ok:
            data["ok"] = self.ok
        return data


def _workpiece(compiled: Compiled, scatter_pct: float | None, seed: int | None,
               physics: str = "plant", piece_yield: float | None = None,
               batch: float = 1.0) -> tuple[Workpiece | None, float]:
    setup = compiled.setup
    if setup is None or setup.material is None or setup.section is None or setup.stock_length is None:
        return None, 1.0
    material = setup.material
    factor = 1.0
    if piece_yield is not None:  # the batch as delivered, whatever the program says of it
        factor = piece_yield / material.yield_stress
        material = replace(material, yield_stress=piece_yield)
    elif scatter_pct:
        factor = 1.0 + scatter_pct / 100.0 * random.Random(seed).gauss(0.0, 1.0)
        material = replace(material, yield_stress=material.yield_stress * factor)
    if batch != 1.0:  # another batch: its yield × batch, the scatter on top
        factor *= batch
        material = replace(material, yield_stress=material.yield_stress * batch)
    return Workpiece(setup.stock_length, setup.section, material, physics), factor


def simulate(path: str, options: Options | None = None, scatter_pct: float | None = None, seed: int | None = None,
             progress=None, physics: str = "plant") -> RunOutcome:
    """Compile; if it passes the checker, run on the simulated machine and measure the part."""
    return execute(compile_file(path, options), scatter_pct, seed, progress, physics)


def execute(compiled: Compiled, scatter_pct: float | None = None, seed: int | None = None, progress=None,
            physics: str = "plant", piece_yield: float | None = None, feedback: bool = True,
            batch: float = 1.0, measure: str = "gauge", ask=None) -> RunOutcome:
    """Run a compiled program on the simulated machine (nothing runs if it has errors)."""
    outcome = RunOutcome(compiled, physics=physics)
    if compiled.errors or compiled.setup is None:
        return outcome
    outcome.tolerance = compiled.setup.tolerance
    if not compiled.ops:
        outcome.sim = SimResult()
        return outcome
    piece, outcome.yield_factor = _workpiece(compiled, scatter_pct, seed, physics, piece_yield, batch)
    controller = compiled.curve.controller() if compiled.curve is not None and feedback else None
    machine = SimulatedMachine(compiled.setup.machine, piece, controller, measure, ask)
    outcome.sim = machine.run(compiled.ops, progress)
    part = outcome.sim.part
    if part is not None and outcome.sim.problem is None:
        from rbcnc.forming.control import last_by_line

        sent = last_by_line(outcome.sim.applied)
        for segment in compiled.segments:
            if segment.line in sent and segment.feed is not None:  # bent at the feed the loop sent
                segment = dataclasses.replace(segment, feed=sent[segment.line].correction.feed)
            outcome.segments.append(judge(segment, part, outcome.tolerance, compiled.setup.machine.straight_sagitta,
                                          compiled.setup.section))
        outcome.stretches = whole_part(outcome.segments, float(part.s[-1]), part)
    return outcome


def whole_part(segments: list[SegmentResult], length: float, part) -> list[dict[str, Any]]:
    """Every stretch of the developed part from its leading end to its trailing end, in order: the
    segments the program bends, and between and around them what no block asked for — the held ends,
    and any straight a G72's L left between two bent zones (check's W507).  Their lengths add up to the
    stock.  Each with its place, its length and, for what nobody asked for, how far it bows."""
    stretches: list[dict[str, Any]] = []
    at = 0.0
    placed = sorted(segments, key=lambda seg: (seg.start, seg.end))
    for seg in [*placed, None]:
        start = length if seg is None else seg.start
        if start - at > 0.5:
            end_kind = "leading end" if not stretches else "trailing end" if seg is None else "straight"
            stretches.append({"kind": end_kind, "line": None, "asked": False, "from": at, "to": start,
                              "length": start - at, "target_radius": None, "rise": part.bow(at, start)})
        if seg is None:
            break
        stretches.append({"kind": seg.kind, "line": seg.line, "asked": True, "from": seg.start, "to": seg.end,
                          "length": seg.end - seg.start, "target_radius": seg.target_radius, "rise": seg.rise,
                          "ok": seg.ok})
        at = max(at, seg.end)
    return stretches


def judge(segment, part, tolerance: float, straight_sagitta: float = 1.0, section=None) -> SegmentResult:
    """A segment against its target, with its measures (sweep, chord, rise); an R0 one is
    straight when it bows less than the profile's ``verify.straight_sagitta`` (mm).  A bend given on a face
    (RADIUS) is also said on that face; one given by its chord and rise (G72 C H, G72 R C) is judged by them
    too, each within ``tolerance`` percent of its own target."""
    measured = part.radius_between(segment.start, segment.end)
    measures = dict(sweep_deg=part.sweep_deg(segment.start, segment.end), chord=part.chord(segment.start, segment.end),
                    rise=part.bow(segment.start, segment.end))
    common = (segment.start, segment.end, segment.feed)
    if segment.target_radius == 0:
        return SegmentResult(segment.line, segment.kind, 0.0, None if math.isinf(measured) else measured, None,
                             measures["rise"] <= straight_sagitta, *common, **measures)
    if math.isinf(measured):
        return SegmentResult(segment.line, segment.kind, segment.target_radius, None, None, False, *common, **measures)
    error = 100.0 * (measured - segment.target_radius) / segment.target_radius
    figure = getattr(segment, "figure", None)
    if figure is not None and figure.to_radius is not None:  # a changing radius (G72 K): judged by how far it turns
        wanted = math.degrees((segment.end - segment.start) / segment.target_radius)
        error = 100.0 * (measures["sweep_deg"] - wanted) / wanted
    result = SegmentResult(segment.line, segment.kind, segment.target_radius, measured, error, abs(error) <= tolerance,
                           *common, **measures)
    if figure is None or (not figure.on_face and figure.chord is None):
        return result
    scale = 1.0
    if figure.on_face and section is not None:
        result.face = figure.face
        result.face_target = figure.radius
        result.face_radius = section.from_neutral(figure.face, measured)
        scale = result.face_radius / measured  # a face's arc is the centre line's, scaled (one sweep)
        if figure.to_radius is None:  # (a changing radius is judged by how far it turns, on any face)
            result.error_pct = 100.0 * (result.face_radius - figure.radius) / figure.radius  # of the target as written
            result.ok = abs(result.error_pct) <= tolerance
    result.face_chord, result.face_rise = result.chord * scale, result.rise * scale
    if figure.chord is not None and figure.rise is not None:
        result.target_chord, result.target_rise = figure.chord, figure.rise
        result.chord_error_pct = 100.0 * (result.face_chord - figure.chord) / figure.chord
        result.rise_error_pct = 100.0 * (result.face_rise - figure.rise) / figure.rise
        result.ok = result.ok and abs(result.chord_error_pct) <= tolerance and abs(result.rise_error_pct) <= tolerance
    return result


def timeline(path: str, options: Options | None = None) -> tuple[Compiled, list[tuple[float, float]]]:
    """(start, duration) of every operation: the simulated machine's kinematics, without forming."""
    compiled = compile_file(path, options)
    if compiled.errors or compiled.setup is None or not compiled.ops:
        return compiled, []
    durations = SimulatedMachine(compiled.setup.machine).run(compiled.ops).durations
    starts = [0.0]
    for seconds in durations[:-1]:
        starts.append(starts[-1] + seconds)
    return compiled, list(zip(starts, durations))


def timeline_json(compiled: Compiled, rows: list[tuple[float, float]]) -> dict[str, Any]:
    """``dry-run --json``: the cycle time and every operation with its start and duration (docs/canon.md)."""
    return {"cycle_time_s": sum(duration for _, duration in rows), "moves": [
        {**op.to_json(), "start_s": start, "duration_s": duration} for op, (start, duration) in zip(compiled.ops, rows)]}


@dataclass(slots=True)
class Recorded:
    curve_path: str
    created: bool
    trials: list[tuple[int, float, float]]  # (line, feed, radius)
    replaced: dict[int, float] = field(default_factory=dict)  # line -> the radius recorded before (--replace)
    on_faces: dict[int, tuple[str, float]] = field(default_factory=dict)  # line -> (face, radius as measured there)

    def to_json(self) -> dict[str, Any]:
        return {"curve": self.curve_path, "created": self.created,
                "trials": [{"line": line, "d": feed, "R": radius, **({"replaced_R": self.replaced[line]}
                                                                      if line in self.replaced else {})}
                           for line, feed, radius in self.trials]}


def _curve_target(record: dict[str, Any], options: Options | None) -> tuple[str, bool]:
    """The curve the run compiled with; a new store curve if it used the prior."""
    from rbcnc.forming.curve import DEFAULT_MODEL, Curve
    from rbcnc.forming.materials import FormingError
    from rbcnc.interp.curves import store_folder
    from rbcnc.store.curves import create_curve, find_in_store, is_database, store_curve

    curve = record.get("curve")
    if isinstance(curve, dict) and isinstance(curve.get("path"), str):
        return curve["path"], False
    machine, material, section = record.get("machine"), record.get("material"), record.get("section")
    if not isinstance(machine, str) or not isinstance(material, str) or not isinstance(section, dict):
        raise RecordError("the run record does not say which machine, material and section were bent")
    base_dir = os.path.dirname(str(record.get("program")))
    folder = store_folder(base_dir, options.curves_dir if options else None)
    found = find_in_store(folder, machine, material, section)  # another record may have made it since the run
    if found is not None:
        return found, False
    if not is_database(folder):
        os.makedirs(folder, exist_ok=True)
    path = store_curve(folder, machine, material, section)
    data = record.get("material_data") if isinstance(record.get("material_data"), dict) else None
    try:
        create_curve(path, Curve(machine, material, section, DEFAULT_MODEL, [], data))
    except FormingError:
        # another record made it between the look and the make (four first parts measured at once): the trial
        # goes into that curve, under its lock, as every later one does
        found = find_in_store(folder, machine, material, section)
        if found is None:
            raise
        return found, False
    return path, True


def record_from_run(record: dict[str, Any], radii: dict[int, float], options: Options | None = None,
                    note: str | None = None, replace: bool = False, on_face: bool = True) -> Recorded:
    """Record measured radii (by G72 line) against the feeds the run record says were bent: one part,
    one trial per line — a line of this run already in the curve is refused (``replace``: replaced).
    ``on_face``: each radius was measured on the face the program gives its bend on (RADIUS INNER: the inside
    of the bend, as the operator reads the drawing), and the curve gets the centre line's; False: the radii are
    the centre line's already (the simulator's)."""
    from rbcnc.forming.bends import Trial
    from rbcnc.jobs import run_records
    from rbcnc.store.curves import read_curve, record_once
    from rbcnc.store.document import already_recorded, measured_as, now_iso

    bent = {segment.line: segment for segment in run_records.bent_segments(record)}
    for line, radius in radii.items():
        if line not in bent:
            lines = ", ".join(str(n) for n in bent)
            raise RecordError(f"no G72 with a radius at line {line} in the run of {record.get('program')}"
                              + (f"; the G72 lines are {lines}" if lines else ""))
        if not radius > 0 or not math.isfinite(radius):
            raise RecordError(f"a measured radius must be positive, not {radius:g}")
    on_faces = {line: (bent[line].face, radius) for line, radius in radii.items()
                 if on_face and bent[line].face != "centre"}
    if on_face:
        radii = {line: radius + bent[line].face_shift for line, radius in radii.items()}
        for line, radius in radii.items():
            if not radius > 0:
                raise RecordError(f"line {line}: R{radius - bent[line].face_shift:g} on the {bent[line].face} face "
                                  "leaves no centre line: is it the radius of that face?")
    target, created = _curve_target(record, options)
    if not replace and not created:  # all or none: refused before the first line is written
        trials = read_curve(target).trials
        for line in radii:
            earlier = measured_as(trials, run_note(record, line))
            if earlier is not None:
                raise already_recorded(target, earlier, trials[earlier])
    program = os.path.basename(str(record.get("program")))
    done: list[tuple[int, float, float]] = []
    replaced: dict[int, float] = {}
    for line, radius in radii.items():
        feed = bent[line].feed
        force = bent[line].force
        run = {"when": record.get("when"), "program": record.get("program"), "sha256": record.get("sha256"),
               "where": record.get("where"), "line": line}
        trial = Trial(feed, radius, now_iso(), program, run_note(record, line, note),
                      F=None if force is None else force / 1000.0)
        _, was = record_once(target, trial, run_note(record, line), replace, run=run)  # checked again, locked
        if was is not None:
            replaced[line] = was.R
        done.append((line, feed, radius))
    return Recorded(target, created, done, replaced, on_faces)


def record_passes(record: dict[str, Any], options: Options | None = None) -> Recorded | None:
    """Each radius measured after a pass in this run (gauge or operator) into the run's curve, with the feed it
    was rolled at and the force read there: an in-process measurement needs no ``rbcnc record``.  Keyed by run,
    line and pass, so a record file replayed records nothing twice."""
    from rbcnc.forming.bends import Trial
    from rbcnc.jobs.run_records import usable_force
    from rbcnc.store.curves import record_once
    from rbcnc.store.document import AlreadyRecorded, now_iso

    rows = [m for m in record.get("measured") or [] if isinstance(m, dict)]
    usable = []
    for row in rows:
        radius, sent, line = row.get("radius"), row.get("sent"), row.get("line")
        if isinstance(line, int) and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                         and v > 0 for v in (radius, sent)):
            usable.append(row)
    if not usable:
        return None
    target, created = _curve_target(record, options)
    program = os.path.basename(str(record.get("program")))
    done: list[tuple[int, float, float]] = []
    count: dict[int, int] = {}
    for row in usable:
        line = row["line"]
        count[line] = count.get(line, 0) + 1
        key = f"{run_note(record, line)}, pass {count[line]}"
        force = usable_force(row.get("force_N"))
        force_kn = None if force is None else force / 1000.0
        trial = Trial(float(row["sent"]), float(row["radius"]), now_iso(), program,
                      f"{key}: measured by the {row.get('source') or 'gauge'}", F=force_kn)
        try:
            record_once(target, trial, key, run={"when": record.get("when"), "program": record.get("program"),
                                                 "line": line})
        except AlreadyRecorded:
            continue
        done.append((line, trial.d, trial.R))
    return Recorded(target, created, done)


def run_note(record: dict[str, Any], line: int, note: str | None = None) -> str:
    """A trial's note: the run (its record's time) and the G72 line it measures, then the operator's own note,
    so the history of parts finds each run's measurements."""
    return f"run {record.get('when')}, line {line}" + (f": {note}" if note else "")


def learn(outcome: RunOutcome, record: dict[str, Any], options: Options | None = None) -> Recorded | None:
    """Record each rolled segment's measured radius with the feed its run record says made it
    (the paper's Fig. 20): the same path as ``rbcnc record``."""
    radii = {s.line: s.radius for s in outcome.segments
             if s.kind == "G72" and s.target_radius > 0 and s.radius and s.feed}
    if not radii:
        return None
    return record_from_run(record, {line: r for line, r in radii.items() if r is not None}, options,
                           f"simulated ({outcome.physics})", on_face=False)


class RecordError(ValueError):
    """A measurement that cannot be recorded (the message says why)."""


def keep_record(outcome: RunOutcome, options: Options | None = None,
                learn_radii: bool = False) -> tuple[str | None, Recorded | None]:
    """After a simulated run that finished: append its run record, and with ``learn_radii``
    record its measured radii through the same path as ``rbcnc record``."""
    from rbcnc.jobs import run_records

    if outcome.sim is None or outcome.sim.problem is not None:
        return None, None
    record = run_records.build(outcome.compiled, "sim", outcome.physics, applied=outcome.sim.applied,
                              measured=outcome.sim.measured)
    path = run_records.append(outcome.compiled.path, record)
    if not learn_radii:
        return path, None
    learnt = learn(outcome, record, options)
    passes = record_passes(record, options)
    if passes is not None and passes.trials:
        if learnt is None:
            return path, passes
        learnt.trials.extend(passes.trials)
    return path, learnt


def record_measurement(path: str, radius: float, line: int | None = None, options: Options | None = None,
                       note: str | None = None, run_file: str | None = None, replace: bool = False) -> Recorded:
    """A radius measured on the part, for the G72 at ``line``: the feed comes from the
    latest run record of the program (never from a fresh compile)."""
    from rbcnc.jobs import run_records

    try:
        record = run_records.latest(path, run_file)
        bent = run_records.bent_segments(record)
    except run_records.RunRecordError as exc:
        raise RecordError(str(exc)) from None
    if line is None:
        if len(bent) != 1:
            lines = ", ".join(str(s.line) for s in bent)
            raise RecordError(f"{path} bent {len(bent)} G72 segments ({lines or 'none'}); say which with --line")
        line = bent[0].line
    return record_from_run(record, {line: radius}, options, note, replace)


def plot_part(outcome: RunOutcome, out: str) -> str:
    """The formed part over the target contour, and the curvature along the length, as ``out`` (PNG/SVG:
    SVG written directly, PNG through matplotlib)."""
    from rbcnc.report import figures

    if figures.image_format(out) == "svg":
        from rbcnc.files.atomic import write_atomic

        write_atomic(out, part_svg(outcome).encode())
        return out
    return figures.save(part_figure(outcome), out)


def _target_curvature(compiled: Compiled, part):
    """The curvature the program asks for at each of the part's points (0: straight)."""
    import numpy as np

    target = np.zeros_like(part.s)
    for segment in compiled.segments:
        if segment.target_radius > 0:
            mask = (part.s >= segment.start) & (part.s <= segment.end)
            target[mask] = 1.0 / segment.target_radius
    return target


def _segment_notes(outcome: RunOutcome) -> list[tuple[float, float, str]]:
    from rbcnc.text.numbers import signed_pct

    notes = []
    for judged in outcome.segments:
        label = "straight" if judged.target_radius == 0 else (
            f"R{judged.radius:.1f} ({signed_pct(judged.error_pct or 0.0, 2)})" if judged.radius else "springs back")
        notes.append(((judged.start + judged.end) / 2, 1000 / judged.target_radius if judged.target_radius else 0.0,
                      label))
    return notes


def formed_so_far(compiled: Compiled, ops: list, physics: str = "plant"):
    """The part as the operations done so far bent it, by the simulator's own physics (``ops``: the program's
    operations up to where the run stands, the one under way cut at the axes' positions now; on the drives,
    the moves their own readings make): the picture of a run under way.  None without a piece to bend."""
    workpiece, _ = _workpiece(compiled, None, None, physics)
    if workpiece is None or compiled.setup is None:
        return None
    return SimulatedMachine(compiled.setup.machine, workpiece).run(ops).part


def moves_read(trace: list[dict[str, float]], line: int = 0) -> list:
    """The moves a run on the drives made, from the drives' own readings in order (each a dict of axes):
    rests and feeds of the canon, for the simulator to bend the piece as the drives moved it."""
    from rbcnc import canon
    from rbcnc.canon import Op

    ops = []
    if trace:  # from the machine's start to the first reading: the clamp first, then the profile, then the rolls
        first = trace[0]
        stages: tuple[tuple[str, ...], ...] = (("U", "P"), ("Z",), ("X1", "X2"))
        for axes in stages:
            moved: dict[str, float] = {axis: first[axis] for axis in axes if axis in first}
            if moved:
                ops.append(Op(canon.RAPID, line, canon.ordered(moved), origin="read"))
    for before, after in zip(trace, trace[1:]):
        changed = {axis: value for axis, value in after.items() if abs(value - before.get(axis, value)) > 1e-6}
        if not changed:
            continue
        if "Z" in changed:  # the profile ran: the side rolls where they stood then, moving with it
            ops.append(Op(canon.FEED, line, canon.ordered({axis: after[axis] for axis in ("Z", "X1", "X2")
                                                            if axis in after}), feed=6000.0, origin="read"))
        else:
            ops.append(Op(canon.RAPID, line, canon.ordered(changed), origin="read"))
    return ops


def live_svg(compiled: Compiled, part, title: str) -> str:
    """The part being bent over its target contour (the run page's picture)."""
    from rbcnc.forming.geometry import contour
    from rbcnc.report.svgchart import Chart

    tx, ty = contour(part.s, _target_curvature(compiled, part))
    chart = Chart()
    shape = chart.panel(title=title, xlabel="x (mm)", ylabel="y (mm)", equal=True)
    shape.line(tx, ty, "--", "grey", "target contour")
    shape.line(part.x, part.y, "-", "C0", "the part as bent")
    return chart.svg()


def part_svg(outcome: RunOutcome) -> str:
    """The picture of :func:`part_figure` as SVG text, drawn without matplotlib (svgchart.py)."""
    from rbcnc.forming.geometry import contour
    from rbcnc.report.svgchart import Chart

    part = outcome.sim.part if outcome.sim is not None else None
    if part is None:
        raise ValueError("no formed part to plot: the run did not finish")
    target = _target_curvature(outcome.compiled, part)
    tx, ty = contour(part.s, target)
    verdict = "within" if outcome.ok else "NOT within"
    chart = Chart()
    shape = chart.panel(title=f"{os.path.basename(outcome.compiled.path)}: {verdict} ±{outcome.tolerance:g} %",
                        xlabel="x (mm)", ylabel="y (mm)", equal=True)
    shape.line(tx, ty, "--", "grey", "target contour")
    shape.line(part.x, part.y, "-", "C0", "formed part (simulated)")
    curvature = chart.panel(xlabel="along the profile from the leading end (mm)", ylabel="curvature (1/m)")
    curvature.line(part.s, target * 1000, "--", "grey", "target")
    curvature.line(part.s, part.curvature * 1000, "-", "C0", "finished (after springback)")
    curvature.line(part.s, part.loaded_curvature * 1000, ":", "C1", "loaded")
    curvature.notes.extend(_segment_notes(outcome))
    return chart.svg()


def part_figure(outcome: RunOutcome):
    """The picture of :func:`plot_part` (a matplotlib figure)."""

    from rbcnc.forming.geometry import contour
    from rbcnc.report import figures

    plt = figures.pyplot()
    part = outcome.sim.part if outcome.sim is not None else None
    if part is None:
        raise ValueError("no formed part to plot: the run did not finish")
    target_curvature = _target_curvature(outcome.compiled, part)
    tx, ty = contour(part.s, target_curvature)
    fig, (ax_shape, ax_curv) = plt.subplots(2, 1, figsize=(10, 8))
    ax_shape.plot(tx, ty, "--", color="grey", label="target contour")
    ax_shape.plot(part.x, part.y, "-", color="C0", label="formed part (simulated)")
    ax_shape.set_aspect("equal", adjustable="datalim")
    ax_shape.set_xlabel("x (mm)")
    ax_shape.set_ylabel("y (mm)")
    verdict = "within" if outcome.ok else "NOT within"
    ax_shape.set_title(f"{os.path.basename(outcome.compiled.path)}: {verdict} ±{outcome.tolerance:g} %")
    ax_shape.legend()
    ax_shape.grid(True, alpha=0.3)
    ax_curv.plot(part.s, target_curvature * 1000, "--", color="grey", label="target")
    ax_curv.plot(part.s, part.curvature * 1000, "-", color="C0", label="finished (after springback)")
    ax_curv.plot(part.s, part.loaded_curvature * 1000, ":", color="C1", label="loaded")
    for x, y, label in _segment_notes(outcome):
        ax_curv.annotate(label, (x, y), textcoords="offset points", xytext=(0, 8), ha="center", fontsize=8)
    ax_curv.set_xlabel("along the profile from the leading end (mm)")
    ax_curv.set_ylabel("curvature (1/m)")
    ax_curv.legend()
    ax_curv.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
