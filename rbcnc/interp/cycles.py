"""The bending cycles G70, G71, G72 (spec §8): checked, then compiled into canon moves.

Process (docs/forming.md, "process model"): the profile takes its curvature at
the pinch from the side roll on the exit side; Z is the material coordinate
at the pinch, measured from the leading end E1 (G70 puts LENGTH/2 there).

- G70: side rolls down, clamp (as M10), profile centre to the pinch.
- G71 E1|E2: both side rolls down; the upper roll brings the end to its margin
  position (the end Q past the pinch); the side roll on that end rises to the
  feed for R; the upper roll drives the end out through the bending zone,
  x0 + OVERLAP mm, so that rolling takes over where the pre-bend stops; the
  roll goes down.
- G72: Q passes over L mm from the current position, alternating direction
  (the first forward), pass k at the feed for a finished curvature of k/Q of
  the target (the last at R exactly), the exit-side roll up and the other
  down; both down after the last pass, and Z at the far end of the span.
  R0 feeds L mm straight.
"""

from __future__ import annotations

from dataclasses import dataclass

from rbcnc import canon
from rbcnc.forming.materials import FormingError
from rbcnc.lang.ast import Const, Hole, Words

from .errors import BlockError

OVERLAP = 20.0  # mm that a pre-bend drives past the roll's reach


@dataclass(frozen=True, slots=True)
class Segment:
    """A bent stretch of the part, as the program meant it (verify judges it)."""

    line: int
    column: int
    kind: str  # "G72", "G71 E1", "G71 E2"
    target_radius: float  # 0: straight
    start: float  # material coordinate from the leading end, mm
    end: float
    feed: float | None  # side-roll feed of the final pass
    passes: int


@dataclass(frozen=True, slots=True)
class Explanation:
    radius: float
    feed: float
    curve: str
    regime: str
    fit: str
    what: str

    def to_json(self) -> dict:
        return {"radius": self.radius, "feed": self.feed, "curve": self.curve, "regime": self.regime, "fit": self.fit, "what": self.what}


def _add_segment(interp, block, col: int, segment: Segment) -> None:
    """Keep the segment; warn when it re-bends stock an earlier segment formed."""
    for earlier in interp.segments:
        overlap = min(earlier.end, segment.end) - max(earlier.start, segment.start)
        if overlap > 1.0 and earlier.target_radius != segment.target_radius:
            shown = "straight" if earlier.target_radius == 0 else f"R{earlier.target_radius:g}"
            interp.report(
                block,
                BlockError(
                    "W503",
                    col,
                    f"{segment.kind} re-bends {overlap:.0f} mm that {earlier.kind} at line {earlier.line} formed {shown}",
                    "give the earlier G72 an L that stops where this one starts",
                ),
            )
            break
    interp.segments.append(segment)


def _positive(words: dict, letter: str, code: int, what: str, scale: float = 1.0) -> float | None:
    if letter not in words:
        return None
    value, col = words[letter]
    if not value > 0:
        raise BlockError("E412", col, f"G{code} {letter}{value:g}: {what} must be positive")
    return value * scale


def check_cycle(interp, block, cycle: tuple[int, int], words: dict) -> None:
    """Check a cycle block's words and setup, then compile it."""
    code, col = cycle
    setup = interp.setup
    missing = setup.missing_for_cycles()
    if missing:
        raise BlockError(
            "E504",
            col,
            f"G{code} needs {', '.join(missing)} before it",
            "for example: MATERIAL \"6063-T5\" / SECTION Z H=40 B=20 T=2 / STOCK LENGTH=1300",
        )
    scale = interp.modal.scale
    if code == 70:
        force = _positive(words, "P", code, "the clamp force")
        _centre(interp, block, col, force)
        return
    if code == 71:
        if "E" not in words:
            raise BlockError("E411", col, "G71 needs E1 (leading end) or E2 (trailing end)")
        end, ecol = words["E"]
        if end not in (1.0, 2.0):
            raise BlockError("E412", ecol, f"G71 E{end:g}: the end is E1 (leading) or E2 (trailing)")
        if "R" not in words:
            raise BlockError("E411", col, "G71 needs R, the finished radius of the end")
        radius = _positive(words, "R", code, "the radius", scale)
        margin = _positive(words, "Q", code, "the straight edge", scale)
        minimum = setup.machine.min_margin
        if margin is not None and margin < minimum:
            raise BlockError(
                "E511",
                words["Q"][1],
                f"G71 Q{words['Q'][0]:g}: the straight edge must be at least {minimum:g} mm on {setup.machine.name}",
                f"use Q{minimum:g} or more, or leave Q out for the minimum",
            )
        _positive(words, "F", code, "the feed rate")
        _prebend(interp, block, col, int(end), radius, words["R"][1], minimum if margin is None else margin)
        return
    if "R" not in words:
        raise BlockError("E411", col, "G72 needs R, the finished radius (R0 for straight)")
    radius, rcol = words["R"]
    if radius < 0:
        raise BlockError("E412", rcol, f"G72 R{radius:g}: a radius cannot be negative", "R0 means straight")
    passes = 1
    if "Q" in words:
        passes_value, qcol = words["Q"]
        if passes_value != int(passes_value) or passes_value < 1:
            raise BlockError("E412", qcol, f"G72 Q{passes_value:g}: the number of passes is a whole number >= 1")
        passes = int(passes_value)
    length = _positive(words, "L", code, "the length", scale)
    _positive(words, "F", code, "the feed rate")
    _roll(interp, block, col, radius * scale, rcol, passes, length)


# ---------------------------------------------------------------------- helpers
def _feed_rate(interp) -> float:
    return interp.modal.feed if interp.modal.feed is not None else interp.setup.machine.default_bending_feed


def _model(interp, col: int):
    if interp.curve is None:
        from .curves import choose

        interp.curve = choose(interp.setup, interp.options.curves_dir, col)
        if interp.curve.path is None:
            setup = interp.setup
            interp.report(
                interp.current_block,
                BlockError(
                    "W502",
                    col,
                    f"no R–d curve for {setup.material.name} {setup.section.describe()} on {setup.machine.name}: compiled with the physical prior",
                    "start one with `rbcnc curve new` and record bends (run --learn) to make the radii exact",
                ),
            )
    return interp.curve


def _feed_for(interp, radius: float, rcol: int, what: str) -> tuple[float, Explanation]:
    choice = _model(interp, rcol)
    model = choice.model
    try:
        low, high = choice.reachable()
    except FormingError as exc:
        raise BlockError("E510", rcol, str(exc)) from None
    if not low <= radius <= high:
        raise BlockError(
            "E510",
            rcol,
            f"R{radius:g} is out of reach: {interp.setup.machine.name} bends this section to R{low:.1f} … R{high:.6g}",
            "below, the side rolls run out of travel (or the upper roll is too big); above, the part springs back straight",
        )
    try:
        prediction = model.feed_for(radius)
    except FormingError as exc:
        raise BlockError("E510", rcol, str(exc)) from None
    feed = prediction.value
    travel = interp.setup.machine.rolls.travel
    if not 0 < feed <= travel:
        raise BlockError("E510", rcol, f"R{radius:g} needs a side-roll feed of {feed:.3f} mm, outside 0 … {travel:g} mm")
    fit = prediction.describe()
    return feed, Explanation(radius, feed, choice.describe(), prediction.regime, fit, what)


def _move(interp, block, col, kind, targets: dict, feed=None, origin=None, explain: Explanation | None = None) -> None:
    current = interp.position
    changed = {axis: value for axis, value in targets.items() if current.get(axis) != value}
    if not changed and kind == canon.RAPID:
        return
    interp._emit(block, kind, col, axes=canon.ordered(changed or targets), feed=feed, origin=origin)
    if explain is not None:
        interp.explanations[len(interp.ops) - 1] = explain


def _rolls_down(interp, block, col, origin) -> None:
    _move(interp, block, col, canon.RAPID, {"X1": 0.0, "X2": 0.0}, origin=origin)


def _centre(interp, block, col: int, force: float | None) -> None:
    machine = interp.setup.machine
    force = machine.default_clamp_force if force is None else force
    _rolls_down(interp, block, col, "G70: side rolls down")
    interp._emit(block, canon.CLAMP, col, axes=canon.ordered({"U": 0.0, "P": force}), origin="G70: clamp")
    _move(interp, block, col, canon.RAPID, {"Z": interp.setup.stock_length / 2}, origin="G70: centre at the pinch")


def _prebend(interp, block, col: int, end: int, radius: float, rcol: int, margin: float) -> None:
    setup = interp.setup
    length = setup.stock_length
    span = setup.machine.rolls.x0 + OVERLAP
    if margin + span > length:
        raise BlockError("E512", col, f"G71 E{end}: the stock ({length:g} mm) is shorter than the pre-bend needs ({margin + span:g} mm)")
    what = f"G71 E{end} R{radius:g}"
    feed, explanation = _feed_for(interp, radius, rcol, what)
    roll = "X2" if end == 1 else "X1"
    start = margin if end == 1 else length - margin
    finish = start + span if end == 1 else start - span
    rate = _feed_rate(interp)
    _rolls_down(interp, block, col, f"{what}: side rolls down")
    _move(interp, block, col, canon.RAPID, {"Z": start}, origin=f"{what}: end to its margin position")
    _move(interp, block, col, canon.RAPID, {roll: feed}, origin=f"{what}: {roll} up to the feed for R", explain=explanation)
    _move(interp, block, col, canon.FEED, {"Z": finish}, feed=rate, origin=f"{what}: drive the end through", explain=explanation)
    _move(interp, block, col, canon.RAPID, {roll: 0.0}, origin=f"{what}: {roll} down")
    low, high = sorted((start, finish))
    _add_segment(interp, block, col, Segment(block.line, block.column(col), f"G71 E{end}", radius, low, high, feed, 1))


def following_end2(interp) -> float | None:
    """The margin of a G71 E2 later in the program (its Q, else the minimum), if there is one."""
    blocks = interp.program.blocks
    for later in blocks[interp.pc + 1 :]:
        body = later.template.body
        if not isinstance(body, Words):
            continue
        values = {}
        for word in body.words:
            node = word.value
            if isinstance(node, Hole):
                values.setdefault(word.letter, []).append(later.numbers[node.index])
            elif isinstance(node, Const):
                values.setdefault(word.letter, []).append(node.value)
        if 71.0 in values.get("G", ()) and values.get("E") == [2.0]:
            q = values.get("Q")
            return q[0] * interp.modal.scale if q else interp.setup.machine.min_margin
    return None


def _roll(interp, block, col: int, radius: float, rcol: int, passes: int, length: float | None) -> None:
    setup = interp.setup
    stock = setup.stock_length
    start = interp.position["Z"]
    if length is None:
        margin = following_end2(interp)
        stop = stock - setup.machine.min_margin if margin is None else stock - margin - (setup.machine.rolls.x0 + OVERLAP)
        length = stop - start
        if length <= 0:
            raise BlockError("E512", col, f"G72 from Z{start:g}: nothing left to roll before the end of the stock", "give L, or position the profile first")
    finish = start + length
    if finish > stock or start < 0:
        raise BlockError(
            "E512", col, f"G72 would roll past the end of the stock: Z{start:g} … Z{finish:g} of 0 … {stock:g}",
            "shorten L or start nearer the leading end",
        )
    rate = _feed_rate(interp)
    what = f"G72 R{radius:g}"
    _rolls_down(interp, block, col, f"{what}: side rolls down")
    if radius == 0:
        _move(interp, block, col, canon.FEED, {"Z": finish}, feed=rate, origin="G72 R0: straight")
        _add_segment(interp, block, col, Segment(block.line, block.column(col), "G72", 0.0, start, finish, None, 1))
        return
    feed = None
    for k in range(1, passes + 1):
        share = k / passes
        pass_radius = radius / share
        label = f"{what} pass {k}/{passes}"
        try:
            feed, explanation = _feed_for(interp, pass_radius, rcol, label)
        except BlockError:
            if k == passes:
                raise
            continue  # a first pass so light that it would spring back straight is skipped
        forward = k % 2 == 1
        roll, other = ("X2", "X1") if forward else ("X1", "X2")
        _move(interp, block, col, canon.RAPID, {other: 0.0, roll: feed}, origin=f"{label}: {roll} up", explain=explanation)
        target = finish if forward else start
        _move(interp, block, col, canon.FEED, {"Z": target}, feed=rate, origin=f"{label}", explain=explanation)
    _rolls_down(interp, block, col, f"{what}: side rolls down")
    if interp.position["Z"] != finish:
        _move(interp, block, col, canon.RAPID, {"Z": finish}, origin=f"{what}: to the end of its span")
    _add_segment(interp, block, col, Segment(block.line, block.column(col), "G72", radius, start, finish, feed, passes))

