"""The gauge along a continuous pass: the in-line meter's closed loop.

A radius gauge downstream of the exit side roll (``gauge.distance_mm`` past
the pinch) reads the finished profile as it leaves the rolls.  Along a
continuous pass (consecutive G72s rolled as one), each reading is of the
material that passed the pinch ``distance`` ago, and the canon says what the
plan aimed at there (``Op.aim``: the finished curvature, and the feed a unit
of curvature takes).  The ratio of the curvature read to the curvature aimed
at, over the correction the feeds then carried, is the machine's bias on this
piece (a softer coil, a worn roll, a curve learnt on another batch).

The bias the gauge sees on the first metre of the pass is taken off the
second, that of the second off the third, and so on: at each metre the
correction becomes the median of what that metre's readings ask (the
correction that would have hit the aim: the one the feeds then carried, times
the curvature aimed at over the curvature read), and every later piece's feed moves by what the correction asks of its aimed
curvature (``feed_per_curvature`` × curvature × (correction − 1)), within the
machine's correction band.  A reading is checked before it counts: its range
(more than 30 % off the aim is a misread), its change (a jump from the
readings before it larger than the gauge's accuracy allows), and its age (a
metre's readings older than ``MAX_AGE`` are dropped).  A metre without
``MIN_READINGS`` good readings changes nothing, and the loop says why: the
pass then runs as planned.

The simulator and the drive link call this one loop, so that what ``verify``
shows is what the drives do.
"""

from __future__ import annotations

import bisect
import math
import statistics
from dataclasses import dataclass, field

METRE = 1000.0  # mm of the pass whose bias is taken off the next
MIN_READINGS = 5  # good readings a metre needs before its bias counts
MAX_AGE = 60.0  # s: a reading older than this when its metre is judged is not used
RANGE = math.log(1.3)  # a reading more than 30 % off its aim: a misread, not a bend
CHANGE = math.log(1.05)  # a reading further than this (plus the gauge's accuracy) from the last good ones: doubtful
LEAST_CURVATURE = 1.0 / 50_000  # 1/mm: flatter than R50 m is a straight, not a bend to measure


@dataclass(frozen=True, slots=True)
class InlineUpdate:
    """The correction changed at a metre of the pass: what the gauge saw there and what follows from it."""

    at: float  # mm of material (the pass's coordinate) where the metre ends
    readings: int  # good readings of that metre
    bias: float  # the median of (curvature read / curvature aimed at / correction then)
    correction: float  # the correction from here on
    doubtful: int  # readings of that metre that were not used

    def to_json(self) -> dict:
        return {"at_mm": round(self.at, 1), "readings": self.readings, "bias": round(self.bias, 5),
                "correction": round(self.correction, 5), "doubtful": self.doubtful}


@dataclass
class InlineLoop:
    """One continuous pass's in-line loop (``start``: where the pass's material begins; ``forward``: Z rises)."""

    start: float
    forward: bool
    accuracy: float  # mm: the gauge's accuracy on the radius
    band: float  # the share of a planned feed a correction may move it
    chord: float = 0.0  # mm the gauge reads over: what it should read is the aim over that length
    correction: float = 1.0
    updates: list[InlineUpdate] = field(default_factory=list)
    said: list[str] = field(default_factory=list)
    _aims: list[tuple[float, float]] = field(default_factory=list)  # (material mm, curvature aimed), in order
    _bent: list[tuple[float, float]] = field(default_factory=list)  # (material mm, correction from there on)
    _readings: list[tuple[float, float, float]] = field(default_factory=list)  # (material mm, bias, when)
    _needed: list[tuple[float, float]] = field(default_factory=list)  # (material mm, ln of the correction it asks)
    _doubtful: int = 0
    _metre: int = 0

    def __post_init__(self) -> None:
        self._bent.append((0.0, self.correction))

    def _along(self, s: float) -> float:
        """Material mm along the pass from its start."""
        return s - self.start if self.forward else self.start - s

    def bending(self, s: float, curvature: float) -> None:
        """The pinch reached material ``s``, where the plan aims at ``curvature`` (the piece's end)."""
        along = self._along(s)
        if not self._aims or along > self._aims[-1][0]:
            self._aims.append((along, curvature))

    def aimed(self, along: float) -> float | None:
        """The curvature aimed at ``along`` mm into the pass (linear between pieces' ends; None: not yet bent)."""
        aims = self._aims
        if not aims or along > aims[-1][0] or along < 0:
            return None
        index = bisect.bisect_left(aims, (along, -math.inf))
        if index == 0:
            return aims[0][1]
        (a, ka), (b, kb) = aims[index - 1], aims[index]
        return ka if b <= a else ka + (kb - ka) * (along - a) / (b - a)

    def _expected(self, along: float, corrected: bool = True) -> float | None:
        """The curvature the gauge would read at ``along`` were the machine as the curve says: the aim times the
        correction the feeds carried there (``corrected``), over the gauge's chord (None: some of it not bent
        yet)."""
        samples = 11 if self.chord > 0 else 1
        total = 0.0
        for index in range(samples):
            at = along + self.chord * (index / (samples - 1) - 0.5) if samples > 1 else along
            aim = self.aimed(at)
            if aim is None:
                return None
            total += aim * (self._correction_at(at) if corrected else 1.0)
        return total / samples

    def _correction_at(self, along: float) -> float:
        index = bisect.bisect_right(self._bent, (along, math.inf)) - 1
        return self._bent[max(index, 0)][1]

    def read(self, s: float, radius: float | None, now: float) -> str | None:
        """A gauge reading of the material at ``s`` (its radius, None: straight or no reading); why it is not
        used (None: it counts towards its metre)."""
        along = self._along(s)
        expected = self._expected(along)
        if expected is None or expected < LEAST_CURVATURE:
            return "no bend aimed at there"
        aim = expected
        if radius is None or not (math.isfinite(radius) and radius > 0):
            self._doubtful += 1
            return "no reading"
        bias = math.log((1.0 / radius) / expected)
        if abs(bias) > RANGE:
            self._doubtful += 1
            return f"R{radius:.1f} is more than 30 % off the aim R{1 / aim:.1f}: a misread"
        recent = [value for _, value, _ in self._readings[-5:]]
        allowed = CHANGE + 3 * self.accuracy / radius
        if len(recent) >= 3 and abs(bias - statistics.median(recent)) > allowed:
            self._doubtful += 1
            return f"R{radius:.1f} jumps {100 * (math.exp(bias - statistics.median(recent)) - 1):+.1f} % from the " \
                   "readings before it"
        plain = self._expected(along, corrected=False) or expected
        needed = math.log(self._correction_at(along) * plain * radius)  # the correction that would have hit the aim
        self._readings.append((along, bias, now))
        self._needed.append((along, needed))
        return None

    def metre_passed(self, gauge_at: float, now: float) -> InlineUpdate | None:
        """The gauge stands at material ``gauge_at``: when it has passed the end of the next metre, that metre's
        bias sets the correction from the pinch's material on (None: no metre ended, or it changed nothing)."""
        along = self._along(gauge_at)
        end = (self._metre + 1) * METRE
        if along < end:
            return None
        self._metre += 1
        fresh = [index for index, (where, _, when) in enumerate(self._readings)
                 if end - METRE <= where < end and now - when <= MAX_AGE]
        stale = sum(1 for where, _, when in self._readings if end - METRE <= where < end and now - when > MAX_AGE)
        mine = [self._readings[index][1] for index in fresh]
        needed = [self._needed[index][1] for index in fresh]
        doubtful, self._doubtful = self._doubtful + stale, 0
        keep = [index for index, reading in enumerate(self._readings) if reading[0] >= end]
        self._readings = [self._readings[index] for index in keep]
        self._needed = [self._needed[index] for index in keep]
        if len(mine) < MIN_READINGS:
            if mine or doubtful:
                self.said.append(f"the gauge gave {len(mine)} good readings on metre {self._metre} of the pass "
                                 f"({doubtful} doubtful): the feeds stay as they were")
            return None
        bias = math.exp(statistics.median(mine))
        self.correction = min(max(math.exp(statistics.median(needed)), math.exp(-RANGE)), math.exp(RANGE))
        update = InlineUpdate(self._along_to_s(end), len(mine), bias, self.correction, doubtful)
        self.updates.append(update)
        return update

    def _along_to_s(self, along: float) -> float:
        return self.start + along if self.forward else self.start - along

    def now_bending(self, s: float) -> None:
        """The correction in force from material ``s`` on (the pinch's, when it changed)."""
        along = self._along(s)
        if self._bent[-1][1] != self.correction:
            self._bent.append((max(along, self._bent[-1][0]), self.correction))

    def feed(self, planned: float, curvature: float, feed_per_curvature: float, low: float, high: float) -> float:
        """The feed to send instead of ``planned`` for a piece aiming at ``curvature``: moved by what the
        correction asks, within the band around the planned feed and ``low`` … ``high`` (the axis' travel)."""
        if planned <= 0 or curvature < LEAST_CURVATURE or feed_per_curvature <= 0 or self.correction == 1.0:
            return planned
        moved = planned + feed_per_curvature * curvature * (self.correction - 1.0)
        moved = min(max(moved, planned * (1 - self.band)), planned * (1 + self.band))
        return min(max(moved, low), high)
