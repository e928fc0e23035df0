"""The loop at the machine: from the force a side roll reads on the piece to the feed that bends it right.

A curve knows the batch it was learnt on; the piece in the rolls may be another (a weaker coil,
a new heat).  Its side roll tells: at rest on the clamped piece at the planned feed d0 it pushes
with F = M0/L(d0), the section's moment at the pinch over the roll's lever (forming/forces.py),
and M0 is the piece's own yield at work (closed-loop roll bending, Hardt et al. 1982).

The controller is pure (readings and plan in, a set-point and its reason out); the simulator and
the drive link call the same one, so that what ``verify`` shows is what the drives do:

1. the curve's model (the physics fit's parameters, or the prior's) places d0: the pinch
   curvature κ0 whose loaded shape the side roll at d0 makes, and the force it would read,
   F_model(d0, yield);
2. the machine's force gain g — what this machine's readings are against that model, for the
   curve's own batch — comes from the trials that carry their force (``F``, kN; every measuring
   run records it).  Without such a trial nothing is corrected: the model alone reads forces 6–10 %
   off a real machine's (its loaded shape and hardening are not the machine's), which is a yield
   6–10 % off, worse than the prior's feed (bench/first_part.py);
3. the piece's yield y is the one whose model force at d0 is F/g (a root in y, all else held:
   the machine's constants are the curve's, only the material is this piece's);
4. the new feed keeps everything the curve learnt and changes the material only:
   d1 = d0 · feed(R, y) / feed(R, y_curve), clamped into the band the check checked.

A reading that is missing, too small to be a bend, outside the band of plausible yields or
unsteady is no ground to move a roll: the feed stays as planned and the reason says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

from .geometry import contact_distance, loaded_radius
from .materials import FormingError
from .physics_fit import fitted_material, ln_feed
from .solve import root
from .springback import bend, elastic_limit_curvature

if TYPE_CHECKING:
    from .prior import Prior

PLAUSIBLE_RADIUS = math.log(1.3)  # a measured pass more than 30 % off its aim: a misread, not a bend
PLAUSIBLE = math.log(1.35)  # a piece's yield more than 35 % off the curve's batch: a reading, not a material
EXPLAINS = 0.7  # the range of ln yield a measured radius may call on (the physics fit's bound): it stands for the
# machine's error too, which on a brand-new machine and curve is the larger part
STEADY = 0.03  # the readings' spread (relative standard deviation of their mean) a correction may rest on
LEAST_FORCE = 50.0  # N: a side roll reading less touches no piece worth correcting for


@dataclass(frozen=True, slots=True)
class Reading:
    """What the machine measured for one adjustable move, at rest at the planned feed."""

    force: float | None  # N, the mean of the samples (None: nothing read)
    samples: int = 0
    spread: float = 0.0  # the standard deviation of the mean, relative to it
    age: float = 0.0  # s from the last sample to the correction


@dataclass(frozen=True, slots=True)
class Correction:
    """The controller's answer: the feed to send, and why."""

    feed: float  # mm, within the band
    planned: float  # mm
    reason: str
    corrected: bool  # False: the planned feed, and ``reason`` says why
    yield_factor: float | None = None  # the piece's yield against the curve's batch
    force: float | None = None  # N, read
    expected: float | None = None  # N, what the curve's batch would read at the planned feed
    clamped: bool = False  # the band stopped it

    def to_json(self) -> dict:
        return {"feed": round(self.feed, 4), "planned": round(self.planned, 4), "corrected": self.corrected,
                "reason": self.reason, "yield_factor": None if self.yield_factor is None else round(self.yield_factor, 5),
                "force_N": None if self.force is None else round(self.force, 1),
                "expected_N": None if self.expected is None else round(self.expected, 1), "clamped": self.clamped}


def _pinch_curvature(prior: Prior, feed: float, params: tuple[float, ...]) -> tuple[float, float]:
    """(κ0, M0) of the model at side-roll feed ``feed``: the pinch curvature whose loaded shape,
    κ_geo = κ0 − pinch·M0/EI − concentration·κ_f, is the circle through the rolls at feed/scale."""
    material = fitted_material(prior, params)
    section = prior.section
    ei = material.modulus * section.inertia
    geometric = 1.0 / loaded_radius(feed / math.exp(params[4]), section.depth, prior.rolls)

    def shape(k0: float) -> float:
        state = bend(section, material, k0)
        return k0 - params[2] * state.moment / ei - params[3] * state.finished_curvature - geometric

    if not (feed > 0 and geometric > 0 and math.isfinite(geometric)):
        raise FormingError("no pinch curvature without a feed")
    low = geometric * 0.2
    high = geometric * 3.0 + elastic_limit_curvature(section, material)
    while shape(high) < 0:
        high *= 2
        if high > 1.0:
            raise FormingError("the model places no pinch curvature at this feed")
    for _ in range(60):
        if shape(low) <= 0:
            break
        low /= 2
    else:
        raise FormingError("the model places no pinch curvature at this feed")
    k0 = root(shape, low, high, xtol=1e-12, rtol=1e-10)
    return k0, bend(section, material, k0).moment


def model_force(prior: Prior, feed: float, params: tuple[float, ...]) -> float:
    """N: the side-roll force the model says a piece needs at ``feed``."""
    _, moment = _pinch_curvature(prior, feed, params)
    return moment / contact_distance(feed, prior.rolls)


@dataclass(frozen=True, slots=True)
class PassMeasure:
    """A radius measured after a pass (the gauge's, or the operator's), and what that pass was."""

    line: int
    aim: float  # mm: the finished radius the pass aimed at
    planned: float  # mm: its planned feed
    sent: float  # mm: the feed it was rolled at
    radius: float | None  # mm measured (None: nothing was)
    source: str  # "gauge" or "operator"
    force: float | None = None  # N read at rest at ``sent``

    def to_json(self) -> dict:
        return {"line": self.line, "aim": round(self.aim, 3), "planned": round(self.planned, 4),
                "sent": round(self.sent, 4), "radius": None if self.radius is None else round(self.radius, 3),
                "source": self.source, "force_N": None if self.force is None else round(self.force, 1)}

    @classmethod
    def from_json(cls, data: dict) -> PassMeasure | None:
        """A measurement as ``to_json`` wrote it (a journal's ``measured`` line); None when it is not one."""
        def number(key: str, optional: bool = False) -> float | None:
            value = data.get(key)
            if value is None and optional:
                return None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(key)
            return float(value)

        try:
            line = data.get("line")
            if isinstance(line, bool) or not isinstance(line, int) or data.get("source") not in ("gauge", "operator"):
                return None
            aim, planned, sent = number("aim"), number("planned"), number("sent")
            assert aim is not None and planned is not None and sent is not None
            return cls(line, aim, planned, sent, number("radius", True), str(data["source"]),
                       number("force_N", True))
        except ValueError:
            return None


@dataclass(frozen=True, slots=True)
class Controller:
    """One curve's model at one machine: turns a reading into a feed."""

    prior: Prior
    params: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)  # the physics fit's (zeros: the prior's)
    gain: tuple[float, float] = (0.0, 0.0)  # ln g = gain[0] + gain[1]·ln(d / 10 mm): the machine's readings
    gain_trials: int = 0  # how many trials with a force the gain rests on

    def force_gain(self, feed: float) -> float:
        return math.exp(self.gain[0] + self.gain[1] * math.log(feed / 10.0))

    def expected_force(self, feed: float) -> float:
        """N: what a piece of the curve's batch reads at ``feed`` on this machine."""
        return model_force(self.prior, feed, self.params) * self.force_gain(feed)

    def piece_yield(self, feed: float, force: float) -> float | None:
        """ln of the piece's yield against the curve's batch (None: no yield within reach explains it)."""
        target = math.log(force / self.force_gain(feed))
        base = self.params

        def gap(u: float) -> float:
            return math.log(model_force(self.prior, feed, (base[0] + u, *base[1:]))) - target

        try:
            g_low, g_high = gap(-PLAUSIBLE), gap(PLAUSIBLE)
        except (FormingError, ValueError):
            return None
        if g_low > 0 or g_high < 0:
            return None
        return root(gap, -PLAUSIBLE, PLAUSIBLE, xtol=1e-7, rtol=0.0)

    def correct(self, radius: float, planned: float, low: float, high: float, reading: Reading) -> Correction:
        """The feed for finished radius ``radius`` on this piece, from ``reading`` at the ``planned`` feed."""
        def keep(why: str, **more) -> Correction:
            return Correction(planned, planned, why, False, **more)

        force = reading.force
        if self.gain_trials == 0:
            return keep("the curve holds no trial with a force yet, so nothing says what this machine reads for "
                        "its batch: the planned feed (record a radius for this run and the next part is corrected)",
                        force=force)
        if force is None or not math.isfinite(force) or reading.samples == 0:
            return keep("no force was read: the planned feed")
        if abs(force) < LEAST_FORCE:
            return keep(f"the side roll reads {force:.0f} N, too little to be bending a piece: the planned feed",
                        force=force)
        if reading.spread > STEADY:
            return keep(f"the force readings scatter ±{100 * reading.spread:.1f} % (more than "
                        f"{100 * STEADY:g} %): the planned feed", force=force)
        try:
            expected = self.expected_force(planned)
        except (FormingError, ValueError):
            return keep("the model places no force at this feed: the planned feed", force=force)
        u = self.piece_yield(planned, abs(force))
        if u is None:
            return keep(f"the side roll reads {force:.0f} N where this batch reads {expected:.0f} N: more than "
                        f"{100 * math.expm1(PLAUSIBLE):.0f} % off, a doubtful reading: the planned feed",
                        force=force, expected=expected)
        base = self.params
        try:
            ratio = math.exp(ln_feed(self.prior, radius, (base[0] + u, *base[1:])) - ln_feed(self.prior, radius, base))
        except (FormingError, ValueError):
            return keep("the model has no feed for this piece's yield: the planned feed", force=force,
                        expected=expected)
        feed, clamped, stopped = _within(planned * ratio, low, high)
        why = (f"reads {force / 1000:.3f} kN, this batch {expected / 1000:.3f} kN: yield ×{math.exp(u):.3f}, "
               f"feed {planned:.3f} -> {feed:.3f} mm{stopped}")
        return Correction(feed, planned, why, True, math.exp(u), force, expected, clamped)

    def from_measurement(self, radius: float, planned: float, low: float, high: float,
                         measured: PassMeasure) -> Correction:
        """The next pass's feed from the radius measured after a pass: the piece bent R_m at the feed d_p sent."""
        def keep(why: str) -> Correction:
            return Correction(planned, planned, why, False)

        measured_radius = measured.radius
        if measured_radius is None or not math.isfinite(measured_radius) or not measured_radius > 0:
            return keep(f"no radius was measured after the pass before the last ({measured.source})")
        if abs(math.log(measured_radius / measured.aim)) > PLAUSIBLE_RADIUS:
            return keep(f"the {measured.source} measured R{measured_radius:.1f} after a pass aimed at "
                        f"R{measured.aim:.1f}: more than {100 * math.expm1(PLAUSIBLE_RADIUS):.0f} % off, a doubtful "
                        "reading")
        base = self.params
        # the one number that explains the measurement: the yield of a piece that, with everything else the curve
        # learnt, bends R_m at the feed sent (the model's local correction carried as it is); then the feed for the
        # target on that piece.  A yield carries across radii as the physics does; a plain feed ratio (the
        # simplest choice) leaves 0.3-0.5 % at a tenth of the feed away (bench/first_part.py)
        target = math.log(measured.sent / measured.planned) + ln_feed(self.prior, measured.aim, base)

        def gap(u: float) -> float:
            return ln_feed(self.prior, measured_radius, (base[0] + u, *base[1:])) - target

        try:
            try:
                u = root(gap, -EXPLAINS, EXPLAINS, xtol=1e-7, rtol=0.0)
                ratio = math.exp(ln_feed(self.prior, radius, (base[0] + u, *base[1:]))
                                 - ln_feed(self.prior, radius, base))
            except (FormingError, ValueError):  # no yield of the model's range explains it: the plain feed ratio
                ratio = math.exp(target - ln_feed(self.prior, measured_radius, base))
        except (FormingError, ValueError):
            return keep(f"the model has no feed for the measured R{measured_radius:.1f}")
        feed, clamped, stopped = _within(planned * ratio, low, high)
        why = (f"the {measured.source} measured R{measured_radius:.1f} after the pass aimed at R{measured.aim:.1f}: "
               f"feed {planned:.3f} -> {feed:.3f} mm{stopped}")
        return Correction(feed, planned, why, True, clamped=clamped)


def _within(wanted: float, low: float, high: float) -> tuple[float, bool, str]:
    """The feed asked for, clamped into the band: (feed, clamped, what to add to the reason)."""
    feed = min(max(wanted, low), high)
    if feed == wanted:
        return feed, False, ""
    return feed, True, f" (the band {low:.3f} … {high:.3f} mm stopped it at {feed:.3f}; it asked {wanted:.3f})"


class PassLoop:
    """One run's adjustable moves, as the simulator and the drive link meet them: which correction each
    gets (a measured pass before it sets the last pass; else the force), and what was measured."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self.rolling: PassMeasure | None = None  # the measured pass under way (no radius yet)
        self.pending: dict[int, PassMeasure] = {}  # line -> the measured pass its next feed takes
        self.measured: list[PassMeasure] = []

    def decide(self, line: int, radius: float, planned: float, low: float, high: float, measure: bool,
               reading: Reading) -> Correction:
        # the latest measurement of this block sets each pass after it; the last pass (not measured) ends the
        # block's, so that a loop's next time through this line starts afresh
        previous = self.pending.get(line) if measure else self.pending.pop(line, None)
        if previous is not None:
            by_radius = self.controller.from_measurement(radius, planned, low, high, previous)
            if by_radius.corrected:
                return by_radius
            by_force = self.controller.correct(radius, planned, low, high, reading)
            return replace(by_force, reason=f"{by_radius.reason}; {by_force.reason}")
        return self.controller.correct(radius, planned, low, high, reading)

    def rolled(self, line: int, radius: float, planned: float, sent: float, measure: bool) -> None:
        """A pass starts at ``sent``: when it is a measured one, its radius is asked for once it is rolled."""
        self.rolling = PassMeasure(line, radius, planned, sent, None, "") if measure else None

    def wants(self, line: int) -> bool:
        """The pass just rolled at ``line`` is one to measure."""
        return self.rolling is not None and self.rolling.line == line

    def replay(self, done: list[tuple[int, float, float, float, bool, PassMeasure | None]]) -> None:
        """Take up a run that stopped: ``done`` holds, in order, each adjustable move done before the stop —
        its line, the radius it aims at, its planned feed, the feed sent, whether it is a measured pass, and
        the measurement taken after it (None: none yet).  The loop then stands as it stood: a measured pass
        sets the passes after it, and one rolled but not yet measured is still ``rolling``."""
        for line, radius, planned, sent, measure, taken in done:
            if not measure:
                self.pending.pop(line, None)  # (its decision took it)
            self.rolled(line, radius, planned, sent, measure)
            if taken is not None:
                self.rolling = None
                if taken.radius is not None or taken.line not in self.pending:
                    self.pending[taken.line] = taken
                self.measured.append(taken)

    def took(self, radius: float | None, source: str, force: float | None = None) -> PassMeasure:
        assert self.rolling is not None
        done = replace(self.rolling, radius=radius, source=source, force=force)
        self.rolling = None
        if radius is not None or done.line not in self.pending:  # a skipped one leaves the earlier standing
            self.pending[done.line] = done
        self.measured.append(done)
        return done


ASK_AGAIN = 0.05  # an operator's radius this far off the pass's aim is taken when entered twice (a typo bends the part)
NOT_A_RADIUS = "a radius in mm, e.g. 1031.5; or nothing, to skip"


def operator_radius(text: str) -> float | None:
    """An operator's entry for a measured pass: a radius in mm (a decimal comma too), None for nothing;
    ValueError (``NOT_A_RADIUS``) for anything else."""
    text = text.strip()
    if not text:
        return None
    try:
        value = float(text.replace(",", "."))
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 < value < 1e7):
        raise ValueError(NOT_A_RADIUS)
    return value


def far_off(radius: float, aim: float) -> bool:
    """The operator's radius is more than ``ASK_AGAIN`` off the pass's aim: ask for it again."""
    return abs(radius / aim - 1) > ASK_AGAIN


def fit_gain(prior: Prior, params: tuple[float, ...], measured: list[tuple[float, float]]) -> tuple[tuple[float, float], int]:
    """ln g = c0 + c1·ln(d/10) from trials (feed mm, force N): constant with one, a line (its slope
    pulled toward 0) with more.  The machine's readings against the model for the curve's batch."""
    points = []
    for feed, force in measured:
        if not (feed > 0 and force > LEAST_FORCE):
            continue
        try:
            points.append((math.log(feed / 10.0), math.log(force / model_force(prior, feed, params))))
        except (FormingError, ValueError):
            continue
    if not points:
        return (0.0, 0.0), 0
    n = len(points)
    mean_x = sum(x for x, _ in points) / n
    mean_y = sum(y for _, y in points) / n
    sxx = sum((x - mean_x) ** 2 for x, _ in points)
    sxy = sum((x - mean_x) * (y - mean_y) for x, y in points)
    slope = sxy / (sxx + 0.02) if n >= 2 else 0.0  # the ridge: a slope needs trials a good way apart
    return (mean_y - slope * mean_x, slope), n


@lru_cache(maxsize=64)
def controller_for(prior: Prior, params: tuple[float, ...], measured: tuple[tuple[float, float], ...]) -> Controller:
    """The controller of one curve (cached: a console or language server builds it per compile)."""
    gain, count = fit_gain(prior, params, list(measured))
    return Controller(prior, params, gain, count)


def band(planned: float, share: float, most: float) -> tuple[float, float]:
    """The band a correction may move a feed in: ±``share`` of it, within 0 … ``most``."""
    return max(planned * (1 - share), 0.0), min(planned * (1 + share), most)


@dataclass(frozen=True, slots=True)
class Applied:
    """What the loop did at one adjustable move of a run: the correction, and the force read after it."""

    index: int  # the op's place in the canon
    line: int
    axis: str
    correction: Correction
    force_after: float | None = None  # N, read at rest at the feed sent (a trial's F)

    def to_json(self) -> dict:
        return {"index": self.index, "line": self.line, "axis": self.axis, **self.correction.to_json(),
                "force_after_N": None if self.force_after is None else round(self.force_after, 1)}


def last_by_line(applied: list[Applied]) -> dict[int, Applied]:
    """The last correction of each source line: the feed its segment's last pass was bent at."""
    return {a.line: a for a in applied}
