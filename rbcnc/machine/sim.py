"""The simulated machine: executes the canon, and forms the part.

Motion: machine/motion.py (trapezoidal moves; a G0 lasts as long as its
slowest axis; a G1 moves Z at the feed and the side rolls with it, linearly
in Z).  Limits and interlocks are checked before every
operation by the same monitor that `rbcnc check` runs (machine/safety.py); an
operation that fails stops the machine.

Forming (docs/forming.md, "process model"): the profile is a line of material
points, 1 mm apart, Z being the point at the pinch.  A point crossing the
pinch takes the loaded curvature of the side roll on the exit side if that
roll is engaged: the profile reaches past the roll's contact on that side, or
the roll was raised under a clamped end with at least the machine's minimum
margin (the four-roll pre-bend).  A point keeps the largest curvature it was
given.  When the part leaves the machine each point springs back
(rbcnc.forming.springback, with the piece's own yield when there is scatter);
the shape is the integral of the curvature, and each segment's radius is a
least-squares circle through its points, as a 3D scanner would measure it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rbcnc import canon
from rbcnc.canon import Op
from rbcnc.forming.geometry import contact_distance, contact_radius, contour, loaded_radius
from rbcnc.forming.materials import Material
from rbcnc.forming.plant import plant_for
from rbcnc.forming.sections import Section
from rbcnc.forming.springback import bend, elastic_limit_curvature

from .motion import op_duration
from .profile import MachineProfile
from .safety import Monitor, Problem

STRAIGHT_CURVATURE = 1e-5  # 1/mm: flatter than R 100 m counts as straight
POINT_SPACING = 0.25  # mm: a curvature step at a segment boundary errs by κ·ds/2 in the angle


@dataclass(slots=True)
class Workpiece:
    """What the forming simulation needs to know about the piece."""

    length: float
    section: Section
    material: Material  # as delivered (scatter already applied)
    physics: str = "plant"  # "plant": the simulator's own physics (forming/plant.py); "prior": the compiler's


@dataclass(slots=True)
class FormedPart:
    s: Any  # numpy arrays: material coordinate from the leading end, mm
    loaded_curvature: Any
    curvature: Any  # finished, after springback
    x: Any
    y: Any
    theta: Any = None  # the heading along the part, worked out when first asked

    def straight_edges(self) -> tuple[float, float]:
        import numpy as np

        bent = np.nonzero(self.curvature > STRAIGHT_CURVATURE)[0]
        if len(bent) == 0:
            return float(self.s[-1]), float(self.s[-1])
        return float(self.s[bent[0]]), float(self.s[-1] - self.s[bent[-1]])

    def bow(self, start: float, end: float) -> float:
        """Largest distance of the points of start … end from their chord, mm."""
        import numpy as np

        mask = (self.s >= start) & (self.s <= end)
        x, y = self.x[mask], self.y[mask]
        if len(x) < 3:
            return 0.0
        dx, dy = x[-1] - x[0], y[-1] - y[0]
        chord = math.hypot(dx, dy)
        if chord == 0:
            return 0.0
        return float(np.max(np.abs((x - x[0]) * dy - (y - y[0]) * dx)) / chord)

    # ------------------------------------------------------------------ part measures
    def point(self, at: float) -> tuple[float, float]:
        """The centre line's point at material coordinate ``at``."""
        import numpy as np

        return float(np.interp(at, self.s, self.x)), float(np.interp(at, self.s, self.y))

    def heading(self, at: float) -> float:
        """The centre line's direction at ``at``, radians (the integral of the curvature)."""
        import numpy as np

        if self.theta is None:
            self.theta = np.concatenate([[0.0], np.cumsum((self.curvature[1:] + self.curvature[:-1]) / 2
                                                          * np.diff(self.s))])
        return float(np.interp(at, self.s, self.theta))

    def sweep_deg(self, start: float, end: float) -> float:
        """How far the centre line turns from ``start`` to ``end``, degrees."""
        return math.degrees(abs(self.heading(end) - self.heading(start)))

    def chord(self, start: float, end: float) -> float:
        """The straight distance between the centre line's points at ``start`` and ``end``, mm."""
        (x0, y0), (x1, y1) = self.point(start), self.point(end)
        return math.hypot(x1 - x0, y1 - y0)

    def measures(self) -> dict[str, Any]:
        """The whole part as a shop checks it: developed length, end-to-end chord, total
        sweep and, for a part that closes (a ring: 330° or more), the gap between its ends."""
        start, end = float(self.s[0]), float(self.s[-1])
        sweep = self.sweep_deg(start, end)
        chord = self.chord(start, end)
        gap = chord if sweep >= 330.0 else None
        if gap is not None and sweep > 360.0:
            # the ends run past each other: an overlap, as long as the part runs on beyond one full turn
            import numpy as np

            self.heading(start)
            turned = np.abs(self.theta - self.theta[0])
            full = float(np.interp(2 * math.pi, turned, self.s)) if turned[-1] >= 2 * math.pi else end
            gap = -(end - full)
        return {"developed_length": end - start, "chord": chord, "sweep_deg": sweep, "ring_gap": gap}

    def radius_between(self, start: float, end: float, trim: float = 0.05) -> float:
        """Least-squares circle fit (Kåsa) to the points of start … end, its ends trimmed."""
        import numpy as np

        span = end - start
        lo, hi = start + trim * span, end - trim * span
        mask = (self.s >= lo) & (self.s <= hi)
        x, y = self.x[mask], self.y[mask]
        if len(x) < 3 or self.bow(lo, hi) < 1e-6:
            return math.inf
        xm, ym = x.mean(), y.mean()
        u, v = x - xm, y - ym
        design = np.column_stack([u, v, np.ones_like(u)])
        rhs = -(u * u + v * v)
        (d, e, f), *_ = np.linalg.lstsq(design, rhs, rcond=None)
        radius_sq = d * d / 4 + e * e / 4 - f
        if radius_sq <= 0 or not math.isfinite(radius_sq):
            return math.inf
        radius = math.sqrt(radius_sq)
        # a near-straight stretch: the fit is a radius far beyond the points' reach
        return math.inf if radius > 1e7 else radius


@dataclass(slots=True)
class SimResult:
    cycle_time: float = 0.0
    durations: list[float] = field(default_factory=list)
    completed: int = 0  # operations done
    problem: Problem | None = None
    failed_op: Op | None = None
    part: FormedPart | None = None
    messages: list[tuple[int, str, str]] = field(default_factory=list)  # (line, text, MSG | DEBUG | PRINT)
    stops: list[tuple[int, bool]] = field(default_factory=list)  # (line, optional)
    applied: list = field(default_factory=list)  # forming.control.Applied: what the force loop did
    measured: list = field(default_factory=list)  # forming.control.PassMeasure: the radii measured after passes
    inline: list = field(default_factory=list)  # forming.inline.InlineUpdate: the gauge along continuous passes
    said: list = field(default_factory=list)  # what the loops at the machine said (a metre the gauge did not judge)


class SimulatedMachine:
    def __init__(self, profile: MachineProfile, workpiece: Workpiece | None = None, controller=None,
                 measure: str = "gauge", ask=None) -> None:
        from rbcnc.forming.control import PassLoop

        self.profile = profile
        self.workpiece = workpiece
        self.controller = controller if profile.adjusts_feeds else None  # forming.control.Controller
        self.loop = PassLoop(self.controller) if self.controller is not None else None
        # a measured pass: "gauge" where the profile has one, "ask" the operator (``ask(line, aim)``), "off"
        self.measure = measure
        self.ask = ask
        self.monitor = Monitor(profile, workpiece.length if workpiece else None)
        self._forming = _Forming(profile, workpiece) if workpiece is not None else None
        self._inline: Any = None  # forming.inline.InlineLoop: the continuous pass under way, read by the gauge
        self._plan_feed = 0.0  # the exit-side roll's planned feed there (before the in-line correction)
        self._aimed: canon.Aim | None = None  # what the last piece aimed at where it ended

    @property
    def position(self) -> dict:
        return self.monitor.position

    @property
    def forming(self) -> _Forming | None:
        """What the rolls did to each material point (None without a workpiece)."""
        return self._forming

    def run(self, ops: list[Op], progress=None) -> SimResult:
        """Execute ``ops``; ``progress(index, op, elapsed_s)`` is told after each."""
        result = SimResult()
        for index, op in enumerate(ops):
            problems = self.monitor.problems(op)
            if problems:
                result.problem, result.failed_op = problems[0], op
                break
            if op.adjust is not None and self.controller is not None and self._forming is not None:
                op = self._adjusted(index, op, result)
            seconds = op_duration(op, self.position, self.profile, index > 0 and ops[index - 1].blend)
            if self._inline_wanted(op):
                rolled = self._along_the_gauge(op, result)
                if rolled is None:
                    break
                op = rolled
            elif self._forming is not None:
                self._inline = None  # a continuous pass ends with the first operation that is not one of its pieces
                self._forming.follow(op, self.position, self.monitor.clamped())
            self.monitor.apply(op)
            if self.loop is not None and op.kind == canon.FEED and self.loop.wants(op.line):
                self._measure_pass(op, result)
            result.durations.append(seconds)
            result.cycle_time += seconds
            result.completed = index + 1
            if op.kind == canon.MESSAGE:
                result.messages.append((op.line, op.message or "", op.origin or "MSG"))
            elif op.kind == canon.STOP:
                result.stops.append((op.line, op.optional))
            if progress is not None:
                progress(index, op, result.cycle_time)
            if op.kind == canon.END:
                break
        if self._forming is not None:
            result.part = self._forming.part()
        return result

    INLINE_STEP = 10.0  # mm of Z between two readings of the gauge along a continuous pass

    def _inline_wanted(self, op: Op) -> bool:
        """A piece of a continuous pass on a machine whose gauge reads along it (and whose profile lets a
        correction move a feed)."""
        gauge = self.profile.gauge
        return (op.aim is not None and op.kind == canon.FEED and op.target("Z") is not None and gauge is not None
                and self.measure == "gauge" and self.profile.correction_band > 0 and self._forming is not None
                and self.workpiece is not None and self.monitor.clamped())

    def _along_the_gauge(self, op: Op, result: SimResult) -> Op | None:
        """Roll ``op`` in steps of ``INLINE_STEP`` mm, the gauge read at each (the material ``distance`` back) and
        the exit roll's feed corrected from what it read (forming/inline.py); the op as it was rolled (None: the
        corrected feed failed the machine's checks, ``result.problem`` says which)."""
        from rbcnc.forming.inline import InlineLoop

        assert op.aim is not None and self._forming is not None and self.profile.gauge is not None
        gauge = self.profile.gauge
        z_from, target = self.position["Z"], op.target("Z")
        assert target is not None
        z_to: float = target
        forward = z_to > z_from
        side = "X2" if forward else "X1"
        if self._inline is None or self._inline.forward != forward:
            self._inline = InlineLoop(z_from, forward, gauge.accuracy, self.profile.correction_band, gauge.chord)
            self._plan_feed = self.position[side]
            self._aimed = op.aim
        loop = self._inline
        limits = self.profile.limits(side)
        plan_from = self._plan_feed
        held = op.target(side)
        plan_to: float = plan_from if held is None else held
        aim_from = self._aimed or op.aim
        steps = max(1, math.ceil(abs(z_to - z_from) / self.INLINE_STEP))
        elapsed = sum(result.durations)
        commanded = self.position[side]
        for step in range(1, steps + 1):
            share = step / steps
            z = z_from + (z_to - z_from) * share
            curvature = aim_from.curvature + (op.aim.curvature - aim_from.curvature) * share
            slope = op.aim.feed_per_curvature if share >= 1 else aim_from.feed_per_curvature + (
                op.aim.feed_per_curvature - aim_from.feed_per_curvature) * share
            planned = plan_from + (plan_to - plan_from) * share
            commanded = loop.feed(planned, curvature, slope, max(limits.min, 0.0), limits.max)
            piece = Op(canon.FEED, op.line, canon.ordered({"Z": z, side: commanded}), feed=op.feed, blend=op.blend)
            problems = self.monitor.problems(piece)
            if problems:
                result.problem, result.failed_op = problems[0], op
                return None
            self._forming.follow(piece, self.position, True)
            self.monitor.apply(piece)
            loop.bending(z, curvature)
            at = z - gauge.distance if forward else z + gauge.distance
            loop.read(at, self._forming.finished_radius_at(at, gauge.chord), elapsed)
            update = loop.metre_passed(at, elapsed)
            if update is not None:
                result.inline.append(update)
                loop.now_bending(z)
            result.said.extend(loop.said)
            loop.said.clear()
        self._plan_feed, self._aimed = plan_to, op.aim
        targets = dict(op.axes)
        targets[side] = commanded
        return op._replace(axes=canon.ordered(targets))

    def _measure_pass(self, op: Op, result: SimResult) -> None:
        """The radius of the pass just rolled: the gauge's (the plant's finished radius at the feed sent, on
        this piece), or the operator's; none when the run measures nothing."""
        assert self.loop is not None and self.loop.rolling is not None
        rolling = self.loop.rolling
        radius, source = None, "gauge"
        if self.measure == "gauge" and self.profile.gauge is not None and self.workpiece is not None:
            radius = self.finished_radius(rolling.sent)
        elif self.measure == "ask" and self.ask is not None:
            radius, source = self.ask(op.line, rolling.aim), "operator"
        else:  # nothing measures here: the last pass runs from the force, as planned
            self.loop.rolling = None
            return
        force = result.applied[-1].force_after if result.applied else None  # at the feed this pass was sent
        result.measured.append(self.loop.took(radius, source, force))

    def _plant_state(self, feed: float):
        """This piece bent at ``feed`` by the plant (None with ``physics="prior"``: the compiler's model)."""
        piece = self.workpiece
        assert piece is not None
        if piece.physics != "plant":
            return None
        return plant_for(self.profile.rolls, piece.section, piece.material, self.profile.side_roll_stiffness).state(feed)

    def _prior(self):
        from rbcnc.forming.prior import Prior

        piece = self.workpiece
        assert piece is not None
        return Prior(self.profile.rolls, piece.section, piece.material)

    def finished_radius(self, feed: float) -> float | None:
        """mm: what this piece springs back to from ``feed`` (None: straight)."""
        state = self._plant_state(feed)
        if state is None:
            return self._prior().finished_radius(feed)
        return 1 / state.finished_curvature if state.finished_curvature > 0 else None

    def side_roll_force(self, feed: float) -> float:
        """N: what the side roll reads at rest at ``feed`` on this piece (its own yield, the plant's physics)."""
        state = self._plant_state(feed)
        if state is None:
            from rbcnc.forming.forces import forces

            return forces(self._prior(), feed).side_roll_force
        return state.side_roll_force

    def _adjusted(self, index: int, op: Op, result: SimResult) -> Op:
        """The force loop at this move, as the drive link runs it: the roll to its planned feed, the force
        read there, the controller's feed sent (the band was checked with the op)."""
        from rbcnc.forming.control import Applied, Reading

        adjust = op.adjust
        assert adjust is not None
        planned = op.target(adjust.axis)
        if planned is None:
            return op
        assert self.loop is not None
        correction = self.loop.decide(op.line, adjust.radius, planned, adjust.low, adjust.high, adjust.measure,
                                      Reading(self.side_roll_force(planned), 1))
        after = self.side_roll_force(correction.feed)
        result.applied.append(Applied(index, op.line, adjust.axis, correction, after))
        self.loop.rolled(op.line, adjust.radius, planned, correction.feed, adjust.measure)
        return op._replace(axes=tuple((a, correction.feed if a == adjust.axis else v) for a, v in op.axes))


class _Forming:
    """The material points of the profile and what the rolls did to them."""

    def __init__(self, profile: MachineProfile, piece: Workpiece) -> None:
        import numpy as np

        self.np = np
        self.profile = profile
        self.piece = piece
        self.rolls = profile.rolls
        count = max(3, int(round(piece.length / POINT_SPACING)) + 1)
        self.s = np.linspace(0.0, piece.length, count)
        self.kappa = np.zeros(count)  # the largest loaded curvature of the circle through pinch and side roll
        self.feed = np.zeros(count)  # the side-roll feed that gave it
        self.prebend = {"X1": False, "X2": False}

    def _overhang(self, side: str, z):
        # the leading end E1 is on the X2 side: the profile to the right of the pinch is 0 … Z
        return z if side == "X2" else self.piece.length - z

    def follow(self, op: Op, position: dict, clamped: bool) -> None:
        np = self.np
        z_to = op.target("Z")
        z_from = position["Z"]
        for side in ("X1", "X2"):
            target = op.target(side)
            if target is None:
                continue
            if target <= 0:
                self.prebend[side] = False
            elif target > position[side] and (z_to is None or z_to == z_from):
                overhang = self._overhang(side, z_from)
                reach = contact_distance(target, self.rolls)
                if clamped and self.profile.min_margin - 1e-6 <= overhang < reach:
                    self.prebend[side] = True  # raised under a clamped end: the four-roll pre-bend
        if z_to is None or z_to == z_from:
            return
        forward = z_to > z_from
        side = "X2" if forward else "X1"
        d_from = position[side]
        d_to = op.target(side) if op.target(side) is not None else d_from
        low, high = min(z_from, z_to), max(z_from, z_to)
        # the points the pinch passes (s is sorted: a slice, not a mask over the whole profile)
        mask = slice(int(np.searchsorted(self.s, low, "left")), int(np.searchsorted(self.s, high, "right")))
        s = self.s[mask]
        if not len(s):
            return
        feed = d_from + (d_to - d_from) * (s - z_from) / (z_to - z_from)
        overhang = self._overhang(side, s)
        reach = contact_distance(feed, self.rolls)
        engaged = (feed > 0) & ((overhang >= reach) | self.prebend[side])
        if not engaged.any():
            return
        radius = contact_radius(np.where(feed > 0, feed, 1.0), self.piece.section.depth, self.rolls)
        curvature = np.where(engaged, 1.0 / radius, 0.0)
        current = self.kappa[mask]
        self.kappa[mask] = np.maximum(current, curvature)
        self.feed[mask] = np.maximum(self.feed[mask], np.where(engaged, feed, 0.0))
        if (overhang >= reach).all():
            self.prebend[side] = False

    def finished_radius_at(self, at: float, chord: float) -> float | None:
        """mm: what a gauge over ``chord`` centred on material ``at`` reads of the finished part (None: off the
        piece, or some of it not bent): the radius of the mean finished curvature under it."""
        np = self.np
        low, high = at - chord / 2, at + chord / 2
        if low < 0 or high > self.piece.length:
            return None
        window = slice(int(np.searchsorted(self.s, low, "left")), int(np.searchsorted(self.s, high, "right")))
        feeds = self.feed[window]
        if not len(feeds) or float(feeds.min()) <= 0:
            return None
        if self.piece.physics == "plant":
            finished = plant_for(self.rolls, self.piece.section, self.piece.material,
                                 self.profile.side_roll_stiffness).finished_for_feeds(feeds)
        else:
            section, material = self.piece.section, self.piece.material
            finished = np.array([bend(section, material, k).finished_curvature for k in self.kappa[window]])
        curvature = float(np.mean(finished))
        return 1.0 / curvature if curvature > 0 else None

    def part(self) -> FormedPart:
        if self.piece.physics == "plant":
            return self.part_from(plant_for(self.rolls, self.piece.section, self.piece.material,
                                            self.profile.side_roll_stiffness).finished_for_feeds(self.feed))
        return self._prior_part()

    def part_from(self, finished) -> FormedPart:
        """The part whose points have the finished curvatures ``finished``."""
        x, y = contour(self.s, finished)
        return FormedPart(self.s, self.kappa.copy(), finished, x, y)

    def _prior_part(self) -> FormedPart:
        """The part as the prior sees it: the circle's curvature, bilinear springback."""
        return self.part_from(self.prior_curvature(self.piece.material))

    def prior_curvature(self, material: Material):
        """The finished curvature of every point with the prior's physics, for ``material``."""
        np = self.np
        section = self.piece.section
        elastic = elastic_limit_curvature(section, material)
        values, where = np.unique(self.kappa, return_inverse=True)
        if len(values) <= 400:  # few distinct curvatures (the usual part): each exactly
            finished = np.array([bend(section, material, k).finished_curvature if k > elastic else 0.0 for k in values])
            springback = finished[where]
        else:  # tapers: a fine table, linear between its points
            top = max(float(values[-1]), 1 / loaded_radius(self.rolls.travel, section.depth, self.rolls)) * 1.01
            grid = np.geomspace(elastic, max(top, elastic * 1.01), 600)
            finished = np.array([bend(section, material, k).finished_curvature for k in grid])
            springback = np.interp(self.kappa, grid, finished, left=0.0)
        springback[self.kappa <= elastic] = 0.0
        return springback
