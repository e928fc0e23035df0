"""A block's plan: what it would do, built without touching the interpreter.

Planning (``Interpreter._plan``) fills a :class:`Draft` — the modal state the
block leaves, the operations it emits, the axis positions after them, the
segments it bends and the warnings it gives — from a copy of the state.  Only
``Interpreter._commit`` applies a draft, so a block that is rejected anywhere
in its planning leaves the state exactly as it was (grbl's
``gc_execute_line``: check everything, then change things).

A draft is also the narrow interface the cycle planners (``cycles.py``) work
through: positions, the machine, the setup, the feed rate, the curve, the
lookahead and ``move``/``emit``; they see nothing else of the interpreter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

from rbcnc import canon
from rbcnc.canon import Op
from rbcnc.lang.ast import Block

from .codes import Code
from .errors import BlockError

if TYPE_CHECKING:
    from rbcnc.machine.profile import MachineProfile

    from .curves import CurveChoice
    from .records import Explanation, Segment
    from .setup import SetupState


@dataclass(slots=True)
class Modal:
    """The modal state (docs/language.md); lengths are held in mm."""

    scale: float = 1.0  # G21 mm; G20 inch -> 25.4
    incremental: bool = False  # G91
    motion: int | None = None  # 0 or 1
    feed: float | None = None  # mm/min


WordMap = dict[str, tuple[float, int]]  # a block's words: letter -> (value, template column)


class Rolling(NamedTuple):
    """A continuous pass under way (docs/language.md, "Continuous passes"): a G72 of one pass left its side roll
    up, its constant feed stopped short of its end, for the next G72 to ramp on from."""

    roll: str  # the side roll that bends: X2 (a single pass runs forward)
    feed: float  # mm: where that roll stands
    radius: float  # the finished radius it bends (0: straight)
    boundary: float  # Z where the segment ends and the next begins
    stop: float  # Z where the constant feed stopped (the ramp starts here)
    line: int  # the G72 that left it


class Span(NamedTuple):
    """A G72 that rolled to its default end, assuming what a later G71 E2 leaves."""

    line: int
    finish: float  # Z where it stopped
    assumed_margin: float | None  # the G71 E2's straight edge it assumed (None: no G71 E2 found)


class Segments(list["Segment"]):
    """The committed segments, in program order, indexed by where they lie on the stock (10 mm buckets): a
    new segment is checked for overlap against its neighbours only, not against every earlier one (a drawing's
    2 000 arcs were 2 000² comparisons, a millisecond a block).

    A segment longer than ``MAX_SPAN`` buckets, or not finite (an untrusted program's ``STOCK LENGTH=1e30``
    puts a segment's end there), is kept apart and is a neighbour of every query; a query that long looks
    only at the buckets that hold a segment.  Counting buckets along such a span never ended."""

    BUCKET = 10.0
    MAX_SPAN = 4096  # buckets (41 m): longer than any stock a machine of this kind bends

    def __init__(self) -> None:
        super().__init__()
        self._buckets: dict[int, list[int]] = {}
        self._wide: list[int] = []

    def _span(self, start: float, end: float) -> range | None:
        """The buckets ``start`` … ``end`` covers (None: more than MAX_SPAN, or not finite)."""
        low, high = sorted((start, end))
        if not (math.isfinite(low) and math.isfinite(high)):
            return None
        first, last = int(low // self.BUCKET), int(high // self.BUCKET)
        return range(first, last + 1) if last - first <= self.MAX_SPAN else None

    def append(self, segment: Segment) -> None:
        index = len(self)
        super().append(segment)
        span = self._span(segment.start, segment.end)
        if span is None:
            self._wide.append(index)
            return
        for bucket in span:
            self._buckets.setdefault(bucket, []).append(index)

    def extend(self, segments: Iterable[Segment]) -> None:
        for segment in segments:
            self.append(segment)

    def near(self, start: float, end: float) -> list[Segment]:
        """The segments that may overlap start … end, in program order."""
        found: set[int] = set(self._wide)
        span = self._span(start, end)
        if span is None:  # a query past MAX_SPAN: the buckets that hold a segment, and those in its range
            low, high = sorted((start, end))
            for bucket, held in self._buckets.items():
                if not (bucket + 1) * self.BUCKET < low and not bucket * self.BUCKET > high:
                    found.update(held)
        else:
            for bucket in span:
                found.update(self._buckets.get(bucket, ()))
        return [self[i] for i in sorted(found)]


def sequence_number(block: Block) -> int | None:
    seq = block.template.seq
    if seq is None:
        return None
    return int(block.literal(seq))


class Draft:
    __slots__ = (
        "block", "setup", "modal", "position", "ops", "explanations", "segments", "earlier_segments",
        "warnings", "moved", "curve", "end", "jump", "rolling", "rolling_out", "rolling_set", "_continues", "span", "span_set", "open_span", "codes", "words", "_seq", "_choose", "_lookahead",
    )

    def __init__(
        self,
        block: Block,
        setup: SetupState,
        modal: Modal,
        position: dict[str, float],
        earlier_segments: list[Segment],
        curve: CurveChoice | None,
        choose: Callable[[int], CurveChoice],
        lookahead: Callable[[], tuple[float | None, int | None]],
        open_span: Span | None,
        rolling: Rolling | None = None,
        continues: Callable[[], bool] | None = None,
    ) -> None:
        self.block = block
        self.setup = setup  # read only: setup statements change it through their own plan
        self.modal = modal  # this block's own copy
        self.position = dict(position)
        self.ops: list[Op] = []
        self.explanations: dict[int, Explanation] = {}  # index in self.ops -> its explanation
        self.segments: list[Segment] = []
        self.earlier_segments = earlier_segments  # the committed ones (read only)
        self.warnings: list[BlockError] = []
        self.moved = False
        self.curve = curve
        self.end = False  # M2/M30: the run ends after this block
        self.jump: tuple[Any, ...] | None = None  # M98/M99: where the run goes after this block (Interpreter)
        self.rolling = rolling  # the continuous pass the last G72 left under way (read only)
        self.rolling_out: Rolling | None = None  # the one this block leaves (when rolling_set)
        self.rolling_set = False
        self._continues = continues
        self.span: Span | None = None  # the open span this block leaves (when span_set)
        self.span_set = False
        self.open_span = open_span
        self.codes: tuple[Code, ...] = ()  # the block's codes (set by the planner)
        self.words: WordMap = {}  # the block's words
        self._seq = sequence_number(block)
        self._choose = choose
        self._lookahead = lookahead

    # ------------------------------------------------------------------ what the planners read
    @property
    def machine(self) -> MachineProfile:
        return self.setup.machine

    def at(self, axis: str) -> float:
        """Where an axis is (U starts open: the machine's to say)."""
        found = self.position.get(axis)
        if found is None:
            found = self.position[axis] = self.machine.open_position
        return found

    @property
    def stock(self) -> float:
        """The stock length (the cycles check that STOCK was given before they ask)."""
        return self.setup.piece()[2]

    def feed_rate(self) -> float:
        """A cycle's feed: the one in force, else the machine's default bending feed."""
        return self.modal.feed if self.modal.feed is not None else self.machine.default_bending_feed

    def model(self, col: int) -> CurveChoice:
        """The curve the cycles compile with, chosen at the first cycle that needs one
        (``col``: the R word, where a curve that cannot be used is reported)."""
        if self.curve is None:
            self.curve = self._choose(col)
            if self.curve.model.outliers:
                count = len(self.curve.model.outliers)
                self.warn(BlockError(
                    "W506", col, f"curve {self.curve.path} has {count} trial(s) left out of the fit: they look far off "
                    "the rest", "check those measurements with `rbcnc curve show`; `curve record --force` keeps one in"))
            if self.curve.path is None:
                material, section, _ = self.setup.piece()
                self.warn(BlockError(
                    "W502", col,
                    f"no R–d curve for {material.name} {section.describe()} on {self.machine.name}: "
                    "compiled with the physical prior",
                    "start one with `rbcnc curve new` and record bends (run --learn) to make the radii exact",
                ))
        return self.curve

    def continues(self) -> bool:
        """The next block is a G72 of one pass that goes on with this one's pass (a continuous pass)."""
        return self._continues() if self._continues is not None else False

    def set_rolling(self, rolling: Rolling | None) -> None:
        self.rolling_out = rolling
        self.rolling_set = True

    def following_end2(self) -> tuple[float | None, int | None]:
        """The straight edge of the next G71 E2 the program reaches (evaluated), and its line."""
        return self._lookahead()

    # ------------------------------------------------------------------ what the planners do
    def emit(self, kind: str, col: int, explain: Explanation | None = None, **fields: Any) -> None:
        op = Op(kind, self.block.line, seq=self._seq, block=self.block, block_col=col, **fields)
        self.ops.append(op)
        for axis, value in op.axes:
            self.position[axis] = value
        if explain is not None:
            self.explanations[len(self.ops) - 1] = explain

    def move(self, col: int, kind: str, targets: dict[str, float], feed: float | None = None, origin: str | None = None,
             explain: Explanation | None = None, adjust: canon.Adjust | None = None, blend: bool = False,
             aim: canon.Aim | None = None) -> None:
        """Move the axes that are not already there (a rapid with nothing to do is left out)."""
        position = self.position
        changed = {axis: value for axis, value in targets.items() if position.get(axis) != value}
        if not changed and kind == canon.RAPID:
            return
        self.emit(col=col, kind=kind, axes=canon.ordered(changed or targets), feed=feed, origin=origin,
                  explain=explain, adjust=adjust, blend=blend, aim=aim)

    def set_span(self, span: Span | None) -> None:
        """The G72 default span this block leaves open (None: it closes the open one)."""
        self.span, self.span_set = span, True

    def warn(self, error: BlockError) -> None:
        self.warnings.append(error)

    def add_segment(self, col: int, segment: Segment) -> None:
        """Keep the segment; warn when it re-bends stock an earlier segment formed."""
        earlier_ones = self.earlier_segments
        near = earlier_ones.near(segment.start, segment.end) if isinstance(earlier_ones, Segments) else earlier_ones
        for earlier in (*near, *self.segments):
            overlap = min(earlier.end, segment.end) - max(earlier.start, segment.start)
            if overlap > 1.0 and earlier.target_radius != segment.target_radius:
                shown = "straight" if earlier.target_radius == 0 else f"R{earlier.target_radius:g}"
                self.warn(BlockError(
                    "W503", col,
                    f"{segment.kind} re-bends {overlap:.0f} mm that {earlier.kind} at line {earlier.line} formed {shown}",
                    "give the earlier G72 an L that stops where this one starts",
                ))
                break
        self.segments.append(segment)
