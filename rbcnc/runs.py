"""What `rbcnc run`, `dry-run`, `verify` and `record` do: compile, execute on
the simulated machine, judge the formed part, and close the adaptive loop.
"""

from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass, field, replace
from typing import Any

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

    def to_json(self) -> dict:
        return {
            "line": self.line,
            "kind": self.kind,
            "target_radius": self.target_radius,
            "radius": self.radius,
            "error_pct": self.error_pct,
            "ok": self.ok,
            "from_mm": self.start,
            "to_mm": self.end,
            "feed": self.feed,
        }


@dataclass(slots=True)
class RunOutcome:
    compiled: Compiled
    sim: SimResult | None = None
    segments: list[SegmentResult] = field(default_factory=list)
    tolerance: float = 1.0
    yield_factor: float = 1.0

    @property
    def ok(self) -> bool:
        return self.sim is not None and self.sim.problem is None and all(s.ok for s in self.segments)

    def straight_edges(self) -> tuple[float, float] | None:
        if self.sim is None or self.sim.part is None:
            return None
        return self.sim.part.straight_edges()

    def to_json(self, with_ok: bool = False) -> dict:
        edges = self.straight_edges()
        data: dict[str, Any] = {
            "cycle_time_s": self.sim.cycle_time if self.sim else None,
            "segments": [s.to_json() for s in self.segments],
            "straight_edges": {"leading": edges[0], "trailing": edges[1]} if edges else None,
            "tolerance_pct": self.tolerance,
        }
        if self.sim is not None and self.sim.problem is not None:
            failed = self.sim.failed_op
            data["stopped"] = {"line": failed.line if failed is not None else None, "code": self.sim.problem.code, "message": self.sim.problem.message}
        if with_ok:
            data["ok"] = self.ok
        return data


def _workpiece(compiled: Compiled, scatter_pct: float | None, seed: int | None,
               physics: str = "plant") -> tuple[Workpiece | None, float]:
    setup = compiled.setup
    if setup is None or setup.material is None or setup.section is None or setup.stock_length is None:
        return None, 1.0
    material = setup.material
    factor = 1.0
    if scatter_pct:
        factor = 1.0 + scatter_pct / 100.0 * random.Random(seed).gauss(0.0, 1.0)
        material = replace(material, yield_stress=material.yield_stress * factor)
    return Workpiece(setup.stock_length, setup.section, material, physics), factor


def simulate(path: str, options: Options | None = None, scatter_pct: float | None = None, seed: int | None = None,
             progress=None, physics: str = "plant") -> RunOutcome:
    """Compile; if it passes the checker, run on the simulated machine and measure the part."""
    return execute(compile_file(path, options), scatter_pct, seed, progress, physics)


def execute(compiled: Compiled, scatter_pct: float | None = None, seed: int | None = None, progress=None,
            physics: str = "plant") -> RunOutcome:
    """Run a compiled program on the simulated machine (nothing runs if it has errors)."""
    outcome = RunOutcome(compiled)
    if compiled.errors or compiled.setup is None:
        return outcome
    outcome.tolerance = compiled.setup.tolerance
    if not compiled.ops:
        outcome.sim = SimResult()
        return outcome
    piece, outcome.yield_factor = _workpiece(compiled, scatter_pct, seed, physics)
    machine = SimulatedMachine(compiled.setup.machine, piece)
    outcome.sim = machine.run(compiled.ops, progress)
    part = outcome.sim.part
    if part is not None and outcome.sim.problem is None:
        for segment in compiled.segments:
            outcome.segments.append(judge(segment, part, outcome.tolerance, compiled.setup.machine.straight_sagitta))
    return outcome


def judge(segment, part, tolerance: float, straight_sagitta: float = 1.0) -> SegmentResult:
    """A segment against its target; an R0 one is straight when it bows less than the
    profile's ``verify.straight_sagitta`` (mm)."""
    measured = part.radius_between(segment.start, segment.end)
    if segment.target_radius == 0:
        sagitta = part.bow(segment.start, segment.end)
        return SegmentResult(segment.line, segment.kind, 0.0, None if math.isinf(measured) else measured, None,
                             sagitta <= straight_sagitta, segment.start, segment.end, segment.feed)
    if math.isinf(measured):
        return SegmentResult(segment.line, segment.kind, segment.target_radius, None, None, False, segment.start,
                             segment.end, segment.feed)
    error = 100.0 * (measured - segment.target_radius) / segment.target_radius
    return SegmentResult(segment.line, segment.kind, segment.target_radius, measured, error, abs(error) <= tolerance,
                         segment.start, segment.end, segment.feed)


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

    def to_json(self) -> dict[str, Any]:
        return {"curve": self.curve_path, "created": self.created,
                "trials": [{"line": line, "d": feed, "R": radius} for line, feed, radius in self.trials]}


def _curve_target(compiled: Compiled, options: Options | None) -> tuple[str, bool]:
    """The curve file the program compiled with; a new store curve if it used the prior."""
    from rbcnc.forming.curve import Curve, material_data
    from rbcnc.forming.store import create_curve, store_name
    from rbcnc.interp.curves import store_folder

    choice = compiled.curve
    if choice is not None and choice.path is not None:
        return choice.path, False
    setup = compiled.setup
    if setup is None:
        raise RecordError(f"{compiled.path} did not compile: nothing to record")
    material, bent, _ = setup.piece()
    folder = store_folder(setup.base_dir, options.curves_dir if options else None)
    os.makedirs(folder, exist_ok=True)
    section = bent.to_json()
    path = os.path.join(folder, store_name(setup.machine.name, material.name, section))
    if not os.path.exists(path):
        create_curve(path, Curve(setup.machine.name, material.name, section, "default", [], material_data(material)))
        return path, True
    return path, False


def learn(outcome: RunOutcome, options: Options | None = None) -> Recorded | None:
    """Record each rolled segment's measured radius with the feed that made it (the paper's Fig. 20)."""
    from rbcnc.forming.curve import Trial
    from rbcnc.forming.store import now_iso, record_trial

    rolled = [s for s in outcome.segments if s.kind == "G72" and s.target_radius > 0 and s.radius and s.feed]
    if not rolled:
        return None
    path, created = _curve_target(outcome.compiled, options)
    program = os.path.basename(outcome.compiled.path)
    done: list[tuple[int, float, float]] = []
    for segment in rolled:
        if segment.feed is None or segment.radius is None:
            continue
        record_trial(path, Trial(segment.feed, segment.radius, now_iso(), program, f"simulated, line {segment.line}"))
        done.append((segment.line, segment.feed, segment.radius))
    return Recorded(path, created, done)


class RecordError(ValueError):
    """A measurement that cannot be recorded (the message says why)."""


def record_measurement(path: str, radius: float, line: int | None = None, options: Options | None = None,
                       note: str | None = None) -> Recorded:
    """A radius measured on the real machine, for the G72 at ``line``: the feed
    comes from compiling the program as it was run."""
    from rbcnc.forming.curve import Trial
    from rbcnc.forming.store import now_iso, record_trial

    compiled = compile_file(path, options)
    if compiled.errors:
        raise RecordError(f"{path} does not pass the checker; fix it first (rbcnc check)")
    rolled = [s for s in compiled.segments if s.kind == "G72" and s.target_radius > 0]
    if line is not None:
        rolled = [s for s in rolled if s.line == line]
        if not rolled:
            lines = ", ".join(str(s.line) for s in compiled.segments if s.kind == "G72" and s.target_radius > 0)
            raise RecordError(f"no G72 with a radius at line {line} of {path}" + (f"; the G72 lines are {lines}" if lines else ""))
    elif len(rolled) != 1:
        lines = ", ".join(str(s.line) for s in rolled)
        raise RecordError(f"{path} has {len(rolled)} G72 segments ({lines or 'none'}); say which with --line")
    if not radius > 0 or not math.isfinite(radius):
        raise RecordError(f"a measured radius must be positive, not {radius:g}")
    segment = rolled[0]
    if segment.feed is None:
        raise RecordError(f"the G72 at line {segment.line} of {path} has no side-roll feed to record against")
    target, created = _curve_target(compiled, options)
    record_trial(target, Trial(segment.feed, radius, now_iso(), os.path.basename(path), note))
    return Recorded(target, created, [(segment.line, segment.feed, radius)])


def plot_part(outcome: RunOutcome, out: str) -> str:
    """The formed part over the target contour, and the curvature along the length."""
    import numpy as np

    from rbcnc import figures
    from rbcnc.forming.geometry import contour
    from rbcnc.forming.reach import signed_pct

    figures.image_format(out)
    plt = figures.pyplot()
    part = outcome.sim.part if outcome.sim is not None else None
    if part is None:
        raise ValueError("no formed part to plot: the run did not finish")
    target_curvature = np.zeros_like(part.s)
    for segment in outcome.compiled.segments:
        if segment.target_radius > 0:
            mask = (part.s >= segment.start) & (part.s <= segment.end)
            target_curvature[mask] = 1.0 / segment.target_radius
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
    for judged in outcome.segments:
        label = "straight" if judged.target_radius == 0 else (
            f"R{judged.radius:.1f} ({signed_pct(judged.error_pct or 0.0, 2)})" if judged.radius else "springs back")
        ax_curv.annotate(label, ((judged.start + judged.end) / 2, 1000 / judged.target_radius if judged.target_radius else 0),
                         textcoords="offset points", xytext=(0, 8), ha="center", fontsize=8)
    ax_curv.set_xlabel("along the profile from the leading end (mm)")
    ax_curv.set_ylabel("curvature (1/m)")
    ax_curv.legend()
    ax_curv.grid(True, alpha=0.3)
    fig.tight_layout()
    return figures.save(fig, out)
