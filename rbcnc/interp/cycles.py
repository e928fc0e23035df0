"""The bending cycles G70, G71, G72 (docs/language.md): checked, then compiled into canon moves.

Process (docs/forming.md, "process model"): the profile takes its curvature at
the pinch from the side roll on the exit side; Z is the material coordinate
at the pinch, measured from the leading end E1 (G70 puts LENGTH/2 there).

- G70: side rolls down, clamp (as M10), profile centre to the pinch.
- G71 E1|E2: both side rolls down; the upper roll brings the end to its margin
  position (the end Q past the pinch); the side roll on that end rises to the
  feed for R; the upper roll drives the end out through the bending zone,
  x0 + the profile's ``bending.prebend_overlap`` mm, so that rolling takes
  over where the pre-bend stops; the roll goes down.
- G72: Q passes over L mm from the current position, alternating direction
  (the first forward), pass k at the feed for a finished curvature of k/Q of
  the target (the last at R exactly; on a machine that measures, the pass
  before the last a margin below the target's feed, and measured:
  ``pass_feeds``), the exit-side roll up and the other down; both down after
  the last pass, and Z at the far end of the span.
  R0 feeds L mm straight.

Each planner works on a :class:`~rbcnc.interp.draft.Draft` only: a cycle
that fails any check leaves nothing behind.
"""

from __future__ import annotations

import bisect
import math
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from rbcnc import canon
from rbcnc.forming.geometry import contact_distance
from rbcnc.forming.materials import FormingError

from .draft import Draft, Rolling, Span, WordMap
from .errors import BlockError
from .records import Explanation, Figure, Segment
from .setup import SetupState

if TYPE_CHECKING:
    from rbcnc.forming.curve import Model
    from rbcnc.forming.prior import Prior


def _positive(words: WordMap, letter: str, code: int, what: str, scale: float = 1.0) -> float | None:
    if letter not in words:
        return None
    value, col = words[letter]
    if not value > 0:
        raise BlockError("E412", col, f"G{code} {letter}{value:g}: {what} must be positive")
    return value * scale


def _example(setup: SetupState) -> list[str]:
    """The three setup lines a cycle needs: the program's own where it gave them, examples where it did not."""
    material = f'MATERIAL "{setup.material.name}"' if setup.material is not None else 'MATERIAL "6063-T5"'
    if setup.section is not None:
        shape = setup.section.to_json()
        section = "SECTION " + " ".join([str(shape["kind"])] + [f"{k}={v:g}" for k, v in shape.items() if k != "kind"])
    else:
        section = "SECTION Z H=40 B=20 T=2"
    stock = "STOCK LENGTH=… (the bar's length, mm)"
    return [material, section, stock]


def plan_cycle(draft: Draft, code: int, col: int, words: WordMap) -> None:
    """Check a cycle block's words and setup, then plan its moves into ``draft``."""
    setup = draft.setup
    missing = setup.missing_for_cycles()
    if missing:
        raise BlockError(
            "E504",
            col,
            f"G{code} needs {', '.join(missing)} before it",
            "for example: " + " / ".join(_example(setup)),
            causes=tuple(missing),
        )
    scale = draft.modal.scale
    draft.moved = True
    if code == 70:
        force = _positive(words, "P", code, "the clamp force")
        _centre(draft, col, force)
        return
    if code == 71:
        if "E" not in words:
            raise BlockError("E411", col, "G71 needs E1 (leading end) or E2 (trailing end)")
        end, ecol = words["E"]
        if end not in (1.0, 2.0):
            raise BlockError("E412", ecol, f"G71 E{end:g}: the end is E1 (leading) or E2 (trailing)")
        if "R" not in words:
            raise BlockError("E411", col, "G71 needs R, the finished radius of the end")
        written = _positive(words, "R", code, "the radius", scale) or 0.0  # R is there: checked above
        figure = Figure(setup.face, written)
        radius = _neutral(draft, figure, words["R"][1], "G71")
        margin = _positive(words, "Q", code, "the straight edge", scale)
        minimum = draft.machine.min_margin
        if margin is not None and margin < minimum:
            raise BlockError(
                "E511",
                words["Q"][1],
                f"G71 Q{words['Q'][0]:g}: the straight edge must be at least {minimum:g} mm on {draft.machine.name}",
                f"use Q{minimum:g} or more, or leave Q out for the minimum",
            )
        _positive(words, "F", code, "the feed rate")
        _prebend(draft, col, int(end), radius, words["R"][1], minimum if margin is None else margin, figure)
        return
    passes = 1
    if "Q" in words:
        passes_value, qcol = words["Q"]
        if passes_value != int(passes_value) or passes_value < 1:
            raise BlockError("E412", qcol, f"G72 Q{passes_value:g}: the number of passes is a whole number >= 1")
        most = draft.machine.max_passes
        if passes_value > most:
            raise BlockError("E412", qcol, f"G72 Q{passes_value:g}: more passes than {draft.machine.name} allows ({most})",
                             "use fewer passes, or raise bending.max_passes in the machine profile")
        passes = int(passes_value)
    if "K" in words:
        _clothoid(draft, col, words, passes, scale)
        return
    figure, rcol, sweep = _g72_figure(words, setup.face, scale, col)
    length = _positive(words, "L", code, "the length", scale)
    radius = _neutral(draft, figure, rcol, "G72") if figure.radius else 0.0
    if sweep is not None:
        length = radius * math.radians(sweep)  # the finished arc's length at the neutral axis
    _positive(words, "F", code, "the feed rate")
    _roll(draft, col, radius, rcol, passes, length, figure)


def _clothoid(draft: Draft, col: int, words: WordMap, passes: int, scale: float) -> None:
    """``G72 R<from> K<to> L|A``: a segment whose curvature changes evenly along its length from 1/R to 1/K (R0 or
    K0: straight at that end), a clothoid, rolled as a piece of a continuous pass (one pass)."""
    kcol = words["K"][1]
    for letter in ("C", "H"):
        if letter in words:
            raise BlockError("E415", words[letter][1], f"G72 K (the radius it ends at) takes L or A, not {letter}",
                             "give the length (L) or the sweep (A) of the changing stretch")
    if passes != 1:
        raise BlockError("E412", words["Q"][1], "G72 … K: a changing radius rolls in one pass",
                         "leave Q out (or Q1)")
    if "R" not in words:
        raise BlockError("E411", col, "G72 K needs R, the radius it starts at (R0: straight there)",
                         "for example G72 R1500 K600 L400")
    start, rcol = words["R"]
    end, _ = words["K"]
    for value, where, letter in ((start, rcol, "R"), (end, kcol, "K")):
        if value < 0:
            raise BlockError("E412", where, f"G72 {letter}{value:g}: a radius cannot be negative", "0 means straight")
    if start == 0 and end == 0:
        raise BlockError("E412", kcol, "G72 R0 K0: straight at both ends is a straight", "write G72 R0 L…")
    sweep = _sweep_angle(words, straight=False)
    face = draft.setup.face
    figure = Figure(face, start * scale, None, None, sweep, end * scale)
    neutral = [_neutral(draft, Figure(face, value * scale), where, "G72") if value else 0.0
               for value, where in ((start, rcol), (end, kcol))]
    curvature = [1.0 / r if r else 0.0 for r in neutral]
    if sweep is not None:
        length = math.radians(sweep) * 2 / (curvature[0] + curvature[1])  # the sweep of an even change
    else:
        given = _positive(words, "L", 72, "the length", scale)
        if given is None:
            raise BlockError("E411", col, "G72 … K needs L or A: the length (or sweep) over which the radius changes",
                             "for example G72 R1500 K600 L400")
        length = given
    _positive(words, "F", 72, "the feed rate")
    rolling = draft.rolling
    begin = rolling.boundary if rolling is not None else draft.at("Z")
    finish = begin + length
    stock = draft.stock
    if finish > stock or begin < 0:
        raise BlockError("E512", col, f"G72 would roll past the end of the stock: Z{begin:g} … Z{finish:g} of 0 … "
                         f"{stock:g}", "shorten L or start nearer the leading end")
    rate = draft.feed_rate()
    what = "G72 " + figure.words()
    draft.set_span(None)
    first_feed, explanation = _feed_for(draft, neutral[0], rcol, f"{what} pass 1/1", figure) if neutral[0] \
        else (0.0, None)
    last_feed = _feed_for(draft, neutral[1], kcol, f"{what}: its last end", figure)[0] if neutral[1] else 0.0
    _continuous(draft, col, neutral[0], rcol, begin, finish, rate, what, figure, end_radius=neutral[1],
                end_feed=last_feed, first_feed=first_feed, explanation=explanation)


def _g72_figure(words: WordMap, face: str, scale: float, col: int) -> tuple[Figure, int, float | None]:
    """A G72's bend as written — R, R with A, R with C, or C with H, on the face RADIUS names — as its figure,
    the column its radius is said at, and its sweep in degrees (None: L, or to the end of the stock)."""
    has = {letter for letter in ("R", "A", "C", "H", "L") if letter in words}
    if "H" in has and "C" not in has:
        raise BlockError("E411", words["H"][1], "G72 H (the rise) goes with C (the chord)",
                         "give both, as G72 C1200 H300: the arc that spans 1200 mm and rises 300 mm")
    if "C" in has:
        ccol = words["C"][1]
        other = "L" if "L" in has else "A" if "A" in has else None
        if other is not None:
            raise BlockError("E415", words[other][1], f"G72 takes C (the chord) or {other}, not both",
                             "give the figures the drawing gives: R with C, C with H, R with A, or L")
        if "R" in has and "H" in has:
            raise BlockError("E415", words["H"][1], "G72 takes R with C, or C with H, not all three",
                             "the chord and one of radius and rise fix the arc")
        chord, _ = words["C"]
        if not chord > 0:
            raise BlockError("E412", ccol, f"G72 C{chord:g}: the chord must be positive")
        chord *= scale
        if "H" in has:
            rise, hcol = words["H"]
            if not rise > 0:
                raise BlockError("E412", hcol, f"G72 H{rise:g}: the rise must be positive", "a straight is G72 R0 L…")
            rise *= scale
            radius = (chord * chord / 4 + rise * rise) / (2 * rise)
            half = math.asin(min(1.0, chord / (2 * radius)))
            sweep = math.degrees(2 * half if rise <= chord / 2 else 2 * math.pi - 2 * half)
            return Figure(face, radius, chord, rise, sweep), ccol, sweep
        if "R" not in has:
            raise BlockError("E411", ccol, "G72 C (the chord) needs R (the radius) or H (the rise)",
                             "for example G72 C1200 H300, or G72 R750 C1200")
        radius, rcol = words["R"]
        if not radius > 0:
            raise BlockError("E412", rcol, f"G72 R{radius:g} C…: a chord spans an arc of a positive radius",
                             "give a straight its length, L")
        radius *= scale
        if chord > 2 * radius:
            raise BlockError("E412", ccol, f"G72 R{words['R'][0]:g} C{words['C'][0]:g}: the chord is longer than the "
                             f"arc's diameter ({2 * radius / scale:g})", "a larger R, or give the rise: C… H…")
        sweep = math.degrees(2 * math.asin(chord / (2 * radius)))
        rise = radius * (1 - math.cos(math.radians(sweep) / 2))
        return Figure(face, radius, chord, rise, sweep), rcol, sweep
    if "R" not in has:
        raise BlockError("E411", col, "G72 needs R, the finished radius (R0 for straight), or C and H, the chord and "
                         "rise", "for example G72 R750 Q3, or G72 C1200 H300")
    radius, rcol = words["R"]
    if radius < 0:
        raise BlockError("E412", rcol, f"G72 R{radius:g}: a radius cannot be negative", "R0 means straight")
    swept = _sweep_angle(words, straight=radius == 0)
    return Figure(face, radius * scale, None, None, swept), rcol, swept


def _sweep_angle(words: WordMap, straight: bool) -> float | None:
    """A G72's A (degrees), checked: not with L, not for a straight, more than 0 and at most 360; None without."""
    if "A" not in words:
        return None
    sweep, acol = words["A"]
    if "L" in words:
        raise BlockError("E415", acol, "G72 takes L (the length) or A (the sweep angle), not both",
                         "give the one the drawing gives")
    if straight:
        raise BlockError("E412", acol, "G72 R0 A…: a straight has no sweep angle", "give a straight its length, L")
    if not 0 < sweep <= 360:
        raise BlockError("E412", acol, f"G72 A{sweep:g}: the sweep angle is more than 0 and at most 360 degrees")
    return float(sweep)


def _neutral(draft: Draft, figure: Figure, col: int, code: str) -> float:
    """The neutral-axis radius of a bend given on a face; a face radius that leaves no neutral axis is an error
    at its word."""
    if not figure.on_face:
        return figure.radius
    _, section, _ = draft.setup.piece()
    radius = section.to_neutral(figure.face, figure.radius)
    if radius <= 0:
        least = section.depth - section.centroid
        raise BlockError("E412", col, f"{code} R{figure.radius:g} on the outer face leaves the neutral axis at "
                         f"R{radius:.3g}: the outer face lies {least:g} mm outside it on {section.describe()}",
                         f"an outer radius is more than {least:g} mm; is it the inner face (RADIUS INNER)?")
    return radius


def _continuous(draft: Draft, col: int, radius: float, rcol: int, start: float, finish: float, rate: float,
                what: str, figure: Figure | None, end_radius: float | None = None, end_feed: float | None = None,
                first_feed: float | None = None, explanation: Explanation | None = None,
                onward: bool | None = None) -> None:
    """One segment of a continuous pass: consecutive G72s of one pass roll as one, the exit-side roll never down
    between them.  Where the radius changes, the side roll ramps from one feed to the next while the profile
    runs (coordinated as G1 is), over the machine's transition length centred on the boundary (at most a quarter
    of either segment); the first segment raises the roll at rest, as a pass does, and the last lowers it.  A
    segment whose radius changes along it (``end_radius``: G72 K) has the feed follow the curvature from one
    end's to the other's."""
    machine = draft.machine
    rolling = draft.rolling
    if first_feed is not None:
        feed = first_feed
    else:
        feed, explanation = (0.0, None) if radius == 0 else _feed_for(draft, radius, rcol, f"{what} pass 1/1",
                                                                      figure)
    last_radius = radius if end_radius is None else end_radius
    last_feed = feed if end_feed is None else end_feed
    half = machine.transition_length / 2
    length = finish - start
    if rolling is not None and rolling.feed <= 0 < feed and start < contact_distance(feed, machine.rolls):
        # the roll is down and the leading end has not reached it yet: only a roll raised at rest under the clamped
        # end bends it there (the four-roll pre-bend), so the straight runs to its end and the roll rises here
        draft.move(col, canon.FEED, {"Z": start}, feed=rate, origin=f"G72 (line {rolling.line}) to its end")  # stops
        rolling = None
    label = f"{what} pass 1/1" + (" (continuous)" if rolling is not None else "")
    if onward is None:
        onward = draft.continues()
    in_half = min(half, length / 4) if rolling is not None else 0.0
    out_half = min(half, length / 4) if onward else 0.0
    fastest = machine.limits("X2").rate * 60.0 * 0.95  # mm/min of the roll, a margin below its limit
    if rolling is None:  # the pass begins: the roll rises at rest, where the force loop may read the piece
        _rolls_down(draft, col, f"{what}: side rolls down")
        if feed > 0:
            draft.move(col, canon.RAPID, {"X1": 0.0, "X2": feed}, origin=f"{label}: X2 up", explain=explanation,
                       adjust=_band(draft, "X2", feed, radius) if end_radius is None else None)
    else:  # the ramp across the boundary, from the last segment's feed to this one's
        ramp_to = start + in_half
        origin = (f"{label}: X2 {rolling.feed:.3f} -> {feed:.3f} mm while the profile runs "
                  f"(line {rolling.line} into line {draft.block.line})")
        at_ramp_end = _radius_at(radius, last_radius, in_half / length) if end_radius is not None else radius
        aim = feed if end_radius is None else _feed_at(draft, rcol, at_ramp_end)
        points = _ramp(draft, rcol, rolling, at_ramp_end, aim, start, ramp_to) if aim != rolling.feed else \
            [(ramp_to, aim)]
        _pieces(draft, col, points, rolling.stop, rolling.feed, rate, fastest, explanation, origin, table=_table(draft, rcol))
    stop = finish - out_half
    if end_radius is None:
        draft.move(col, canon.FEED, {"Z": stop}, feed=draft.feed_rate(), origin=label, explain=explanation,
                   blend=onward, aim=_aim(_table(draft, rcol), draft.position.get("X2", feed)))
    else:  # the radius changes along the segment: the feed follows the curvature, piece by piece
        here = draft.position["Z"]
        was = draft.position.get("X2", 0.0)
        first = 1.0 / radius if radius else 0.0
        last = 1.0 / last_radius if last_radius else 0.0
        pieces = max(2, min(32, math.ceil(abs(last_feed - was) / RAMP_PIECE)))
        table = _table(draft, rcol)
        points = []
        for index in range(1, pieces + 1):
            z = here + (stop - here) * index / pieces
            share = (z - start) / length
            points.append((z, _feed_giving(table, first + (last - first) * share)))
        _pieces(draft, col, points, here, was, rate, fastest, explanation, label, last_blend=onward, table=table)
    if onward:
        draft.set_rolling(Rolling("X2", draft.position.get("X2", last_feed), last_radius, finish, stop,
                                  draft.block.line))
    else:
        draft.set_rolling(None)
        _rolls_down(draft, col, f"{what}: side rolls down")
    block = draft.block
    target = radius if end_radius is None else _mean_radius(radius, last_radius)
    draft.add_segment(col, Segment(block.line, block.column(col), "G72", target, start, finish,
                                   feed if radius else None, 1, figure))


def _pieces(draft: Draft, col: int, points: list[tuple[float, float]], at: float, was: float, rate: float,
            fastest: float, explanation: Explanation | None, origin: str, last_blend: bool = True,
            table: tuple[list[float], list[float]] | None = None) -> None:
    """FEED pieces to each (Z, X2) of ``points``, Z slowed where the side roll could not keep up (as G1 must);
    each with what it aims at where it ends (``table``: the curve's finished curvatures)."""
    for index, (to, step) in enumerate(points):
        speed = rate
        if step != was and to > at:
            speed = min(rate, fastest * (to - at) / abs(step - was))
        draft.move(col, canon.FEED, {"Z": to, "X2": round(step, 6)}, feed=speed, explain=explanation, origin=origin,
                   blend=last_blend or index < len(points) - 1, aim=None if table is None else _aim(table, step))
        at, was = to, step


def _aim(table: tuple[list[float], list[float]], feed: float) -> canon.Aim:
    """What a piece ending at ``feed`` aims at: the finished curvature the curve's table gives there, and the feed
    a unit of curvature takes there (0 where the table is flat: nothing to correct with)."""
    feeds, values = table
    if feed <= 0:
        return canon.Aim(0.0, 0.0)
    index = min(max(bisect.bisect_left(feeds, feed), 1), len(feeds) - 1)
    f0, f1, k0, k1 = feeds[index - 1], feeds[index], values[index - 1], values[index]
    curvature = k0 + (k1 - k0) * (min(feed, f1) - f0) / (f1 - f0) if f1 > f0 else k1
    return canon.Aim(curvature, (f1 - f0) / (k1 - k0) if k1 > k0 else 0.0)


def _radius_at(first: float, last: float, share: float) -> float:
    """The radius a share of the way along a segment whose curvature changes evenly from 1/first to 1/last."""
    a = 1.0 / first if first else 0.0
    b = 1.0 / last if last else 0.0
    curvature = a + (b - a) * share
    return 1.0 / curvature if curvature > 0 else 0.0


def _mean_radius(first: float, last: float) -> float:
    """The radius of the arc that turns as far over the same length (of the mean curvature)."""
    curvature = ((1.0 / first if first else 0.0) + (1.0 / last if last else 0.0)) / 2
    return 1.0 / curvature if curvature > 0 else 0.0


def _feed_at(draft: Draft, rcol: int, radius: float) -> float:
    if not radius:
        return 0.0
    return _feed_giving(_table(draft, rcol), 1.0 / radius)


RAMP_STEPS = 16  # at most, pieces of a continuous pass's ramp, each linear in the feed
RAMP_PIECE = 0.75  # mm of feed a piece changes by at most (a small change is one piece)
_TABLE_POINTS = 241  # feeds the finished-curvature table of a curve samples, from 0 to the side roll's travel
_TABLES: dict[tuple[Any, float], tuple[list[float], list[float]]] = {}


def _curvatures(model: Model, travel: float) -> tuple[list[float], list[float]]:
    """Feeds 0 … ``travel`` and the finished curvature each gives (0 where the part springs back straight), never
    falling: a continuous pass's ramp is shaped on it.  Worked out once a curve per process (a few hundred of its
    predictions), never kept in a file."""
    key = (model.key, travel)
    found = _TABLES.get(key)
    if found is not None:
        return found
    feeds = [travel * index / (_TABLE_POINTS - 1) for index in range(_TABLE_POINTS)]
    curvature: list[float] = []
    for feed in feeds:
        try:
            value = 1.0 / model.radius_for(feed).value if feed > 0 else 0.0
        except FormingError:
            value = 0.0
        curvature.append(max(value, curvature[-1]) if curvature else value)
    if len(_TABLES) > 32:
        _TABLES.clear()
    found = _TABLES[key] = (feeds, curvature)
    return found


def _table(draft: Draft, rcol: int) -> tuple[list[float], list[float]]:
    """The finished-curvature table of the curve the cycles compile with, over the side roll's travel."""
    return _curvatures(draft.model(rcol).model, draft.machine.limits("X2").max)


def _feed_giving(table: tuple[list[float], list[float]], curvature: float) -> float:
    """The least feed whose finished curvature is ``curvature`` (interpolated in the table)."""
    feeds, values = table
    if curvature <= 0:
        return 0.0
    index = bisect.bisect_left(values, curvature)
    if index >= len(values):
        return feeds[-1]
    if index == 0 or values[index] == values[index - 1]:
        return feeds[index]
    share = (curvature - values[index - 1]) / (values[index] - values[index - 1])
    return feeds[index - 1] + share * (feeds[index] - feeds[index - 1])


def _ramp(draft: Draft, rcol: int, rolling: Rolling, after: float, feed: float, boundary: float,
          end: float) -> list[tuple[float, float]]:
    """The ramp of a continuous pass from the last segment's feed (its constant feed stopped at
    ``rolling.stop``) to ``feed`` for radius ``after`` (0: straight) at ``end``: (Z, feed) at the end of each of
    its pieces, each linear in the feed (one for each RAMP_PIECE mm of feed, at most RAMP_STEPS, and one at least
    on either side of the boundary where the two sides differ in length).  The feeds are those whose finished
    curvature changes evenly along each side of the boundary, and at the boundary is the mean of the two
    radii's weighted by the lengths of the sides: the part turns as much across the ramp as it would with the
    curvature stepping at the boundary, as drawn.  A ramp even in the feed would bend less (a feed below the
    elastic limit bends nothing, and the curvature a feed gives is not in proportion to it)."""
    before, was, stop = rolling.radius, rolling.feed, rolling.stop
    first = 1.0 / before if before else 0.0
    last = 1.0 / after if after else 0.0
    left, right = boundary - stop, end - boundary
    middle = (first * left + last * right) / (left + right)
    pieces = max(1, min(RAMP_STEPS, math.ceil(abs(feed - was) / RAMP_PIECE)))
    if abs(left - right) > 1e-6:
        pieces = max(pieces, 2)
    if pieces == 1:
        return [(end, feed)]
    table = _table(draft, rcol)
    on_left = max(1, min(pieces - 1, round(pieces * left / (left + right))))
    knots = [(stop + left * index / on_left, first + (middle - first) * index / on_left) for index in range(1, on_left + 1)]
    on_right = pieces - on_left
    knots += [(boundary + right * index / on_right, middle + (last - middle) * index / on_right)
              for index in range(1, on_right + 1)]
    low, high = sorted((was, feed))
    points = [(z, round(min(max(_feed_giving(table, curvature), low), high), 6)) for z, curvature in knots[:-1]]
    return points + [(end, feed)]


# ---------------------------------------------------------------------- helpers
def _feed_for(draft: Draft, radius: float, rcol: int, what: str,
              figure: Figure | None = None) -> tuple[float, Explanation]:
    from rbcnc.forming.curve import feed_within_reach

    choice = draft.model(rcol)
    tolerance = draft.setup.tolerance
    try:
        prediction = feed_within_reach(choice.model, radius, tolerance, inch=draft.modal.scale != 1.0,
                                       reach=choice.reachable(tolerance))
    except FormingError as exc:
        raise BlockError("E510", rcol, str(exc), "a larger radius, a wider TOLERANCE, or another machine") from None
    feed = prediction.value
    from rbcnc.forming.forces import forces

    load = forces(choice.model.prior, feed)
    machine = draft.machine
    if load.side_roll_force_kn > machine.side_roll_force_kn:
        raise BlockError("E516", rcol, f"{what} needs a side-roll force of {load.side_roll_force_kn:.1f} kN; "
                         f"{machine.name}'s side rolls give {machine.side_roll_force_kn:g} kN",
                         "a larger radius, a lighter section, or a stronger machine (limits.side_roll_force_kN)")
    if load.drive_torque > machine.drive_torque_nm:
        raise BlockError("E516", rcol, f"{what} needs a drive torque of {load.drive_torque:.0f} N·m; "
                         f"{machine.name}'s upper roll gives {machine.drive_torque_nm:g} N·m",
                         "a larger radius, a lighter section, or a stronger machine (limits.drive_torque_Nm)")
    return feed, Explanation(radius, feed, choice.describe(), prediction.regime, prediction.describe(), what,
                             load.side_roll_force_kn, load.drive_torque, choice.model, prediction, figure)


# How far below the target's feed a measured pass rolls on a machine that measures, by how much the curve
# knows: a pass tighter than the target cannot be opened again, so the measured pass must stay on the open side
# of the curve's error.  In feed, not radius: near the elastic limit a feed error of a few per cent is a radius
# error of ten.  The prior alone is 2-9 % off in feed on a machine it was not fitted to (bench/first_part.py).
FEED_MARGIN = {"prior": 0.10, "one-trial": 0.05, "fit": 0.02}
BATCH = 0.15  # and at least the feed a batch this much weaker needs less: a curve knows the batches it has bent


def measured_margin(model: Model, radius: float) -> float:
    """The feed margin of a measured pass at ``radius``: the curve's own (FEED_MARGIN) or what a batch BATCH
    weaker would take off the feed there, whichever is more (near the elastic limit the second is larger)."""
    from rbcnc.forming.physics_fit import ln_feed

    margin = FEED_MARGIN.get(model.regime, FEED_MARGIN["prior"])
    params = model.params
    try:  # two materials, each for every radius of the program: through their tables (exact=False)
        weaker = ln_feed(model.prior, radius, (params[0] + math.log(1 - BATCH), *params[1:]), exact=False)
        batch = -math.expm1(weaker - ln_feed(model.prior, radius, params, exact=False))
    except (FormingError, ValueError):
        batch = 0.0
    return min(max(margin, batch), 0.3)


def pass_feeds(passes: int, margin: float | None) -> list[tuple[float, float | None]]:
    """Each pass's aim, as (share of the target's curvature, or None) and (share of the target's feed, or None).
    As planned (``margin`` None): pass k of Q at k/Q of the target's curvature, the last at R.  On a machine that
    measures: the pass before the last at (1 − margin) of the target's feed; with three passes or more, the one
    before it there and the pass before the last at 1 − FEED_MARGIN["fit"] of it, or half the margin where that is
    less (its feed already corrected by a measurement; the feeds rise pass by pass); the passes before share the
    curvature."""
    plan: list[tuple[float, float | None]]
    if margin is None or passes == 1:
        plan = [(k / passes, None) for k in range(1, passes + 1)]
        return plan
    if passes == 2:
        plan = [(0.0, 1.0 - margin), (1.0, None)]
        return plan
    first = passes - 2
    plan = [(0.0, 1.0 - margin) if k == first else (k / (first + 1), None) for k in range(1, first + 1)]
    # the pass after the measured one rises toward the target: never at the measured pass's own feed (a repeated
    # feed bends nothing and costs its cycle time), at most half its margin below the target
    return plan + [(0.0, 1.0 - min(FEED_MARGIN["fit"], margin / 2)), (1.0, None)]


def _band(draft: Draft, roll: str, feed: float, radius: float, measure: bool = False) -> canon.Adjust | None:
    """The band the force loop may move ``feed`` in (None: this machine measures nothing, or its profile
    allows no correction): ±``bending.correction_band``, within the side roll's travel, the upper roll's
    limit and the side-roll force limit, so that every value the loop may send is one the check passed."""
    machine = draft.machine
    if not machine.adjusts_feeds:
        return None
    prior = draft.model(0).model.prior
    low, high = _band_ends(prior, feed, machine.correction_band, machine.axes[roll].max,
                           machine.side_roll_force_kn * 1000.0)
    return canon.Adjust(roll, radius, low, high, measure)


@lru_cache(maxsize=32768)
def _band_ends(prior: Prior, feed: float, share: float, travel: float, limit: float) -> tuple[float, float]:
    """The band's ends (remembered in this process, as the feeds are): within ``share`` of ``feed``, the side
    roll's ``travel``, the upper roll's limit and the side-roll force ``limit`` (N)."""
    from rbcnc.forming.control import band
    from rbcnc.forming.forces import forces

    low, high = band(feed, share, min(prior.max_feed(), travel))

    def force(d: float) -> float:
        return forces(prior, d).side_roll_force

    if high > feed and force(high) > limit:  # the top of the band pushes past the cylinder: lower it
        lo, hi = feed, high
        for _ in range(30):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if force(mid) <= limit else (lo, mid)
        high = lo
    return round(low, 6), round(max(high, feed), 6)


def _rolls_down(draft: Draft, col: int, origin: str) -> None:
    draft.move(col, canon.RAPID, {"X1": 0.0, "X2": 0.0}, origin=origin)


def _centre(draft: Draft, col: int, force: float | None) -> None:
    force = draft.machine.default_clamp_force if force is None else force
    _rolls_down(draft, col, "G70: side rolls down")
    draft.emit(canon.CLAMP, col, axes=canon.ordered({"U": 0.0, "P": force}), origin="G70: clamp")
    draft.move(col, canon.RAPID, {"Z": draft.stock / 2}, origin="G70: centre at the pinch")


def prebend_span(draft: Draft) -> float:
    """How far a pre-bend drives the end: to the side roll's reach and past it."""
    return draft.machine.rolls.x0 + draft.machine.prebend_overlap


def _prebend(draft: Draft, col: int, end: int, radius: float, rcol: int, margin: float,
             figure: Figure | None = None) -> None:
    length = draft.stock
    span = prebend_span(draft)
    if margin + span > length:
        raise BlockError("E512", col, f"G71 E{end}: the stock ({length:g} mm) is shorter than the pre-bend needs ({margin + span:g} mm)")
    what = f"G71 E{end} " + (figure.words() if figure is not None and figure.on_face else f"R{radius:g}")
    feed, explanation = _feed_for(draft, radius, rcol, what, figure)
    roll = "X2" if end == 1 else "X1"
    start = margin if end == 1 else length - margin
    finish = start + span if end == 1 else start - span
    rate = draft.feed_rate()
    _rolls_down(draft, col, f"{what}: side rolls down")
    draft.move(col, canon.RAPID, {"Z": start}, origin=f"{what}: end to its margin position")
    draft.move(col, canon.RAPID, {roll: feed}, origin=f"{what}: {roll} up to the feed for R", explain=explanation,
               adjust=_band(draft, roll, feed, radius))
    draft.move(col, canon.FEED, {"Z": finish}, feed=rate, origin=f"{what}: drive the end through", explain=explanation)
    draft.move(col, canon.RAPID, {roll: 0.0}, origin=f"{what}: {roll} down")
    low, high = sorted((start, finish))
    block = draft.block
    if end == 2:
        _meet_open_span(draft, col, low, margin)
    draft.add_segment(col, Segment(block.line, block.column(col), f"G71 E{end}", radius, low, high, feed, 1, figure))


def _meet_open_span(draft: Draft, col: int, low: float, margin: float) -> None:
    """A G72 that rolled to its default end assumed where this G71 E2 starts: say so when it did not."""
    span = draft.open_span
    draft.set_span(None)  # this pre-bend closes it
    if span is None or abs(span.finish - low) <= 0.5:
        return
    assumed = "no G71 E2" if span.assumed_margin is None else f"a straight edge of {span.assumed_margin:g} mm"
    what = "leaves" if span.finish < low else "overlaps"
    gap = abs(low - span.finish)
    draft.warn(BlockError(
        "W504", col,
        f"the G72 at line {span.line} rolled to Z{span.finish:g} assuming {assumed}; this G71 E2 (Q{margin:g}) "
        f"starts at Z{low:g}: it {what} {gap:.1f} mm" + (" unbent" if what == "leaves" else ""),
        "give that G72 an L, so that its span does not depend on what follows",
    ))


def _roll(draft: Draft, col: int, radius: float, rcol: int, passes: int, length: float | None,
          figure: Figure | None = None) -> None:
    machine = draft.machine
    stock = draft.stock
    rolling = draft.rolling if passes == 1 else None  # a continuous pass goes on from the G72 before
    start = rolling.boundary if rolling is not None else draft.at("Z")
    default_span = length is None
    assumed = None
    if length is None:
        assumed, _ = draft.following_end2()
        stop = stock - machine.min_margin if assumed is None else stock - assumed - prebend_span(draft)
        length = stop - start
        if length <= 0:
            raise BlockError("E512", col, f"G72 from Z{start:g}: nothing left to roll before the end of the stock", "give L, or position the profile first")
    finish = start + length
    if finish > stock or start < 0:
        raise BlockError(
            "E512", col, f"G72 would roll past the end of the stock: Z{start:g} … Z{finish:g} of 0 … {stock:g}",
            "shorten L or start nearer the leading end",
        )
    rate = draft.feed_rate()
    shown = figure is not None and radius and (figure.on_face or figure.chord is not None)
    what = "G72 " + (figure.words() if shown and figure is not None else f"R{radius:g}")
    if figure is not None and figure.chord is not None and figure.sweep is not None:  # what the chord makes
        what += f" (R{figure.radius:.6g} A{figure.sweep:.3f})"
    block = draft.block
    draft.set_span(Span(block.line, finish, assumed) if default_span else None)
    onward = passes == 1 and draft.continues()  # the next block goes on with this pass
    if passes == 1 and (rolling is not None or onward):
        _continuous(draft, col, radius, rcol, start, finish, rate, what, figure, onward=onward)
        return
    _rolls_down(draft, col, f"{what}: side rolls down")
    if radius == 0:
        draft.move(col, canon.FEED, {"Z": finish}, feed=rate, origin="G72 R0: straight")
        draft.add_segment(col, Segment(block.line, block.column(col), "G72", 0.0, start, finish, None, 1, figure))
        return
    feed = None
    measuring = machine.adjusts_feeds and passes > 1
    model = draft.model(rcol).model
    margin = measured_margin(model, radius) if measuring else None
    target_feed = None
    for k, (share, feed_share) in enumerate(pass_feeds(passes, margin), 1):
        label = f"{what} pass {k}/{passes}"
        if feed_share is None:
            pass_radius = radius / share
        else:  # a measured pass: a feed a margin below the target's, and the radius the curve says it gives
            if target_feed is None:
                target_feed, _ = _feed_for(draft, radius, rcol, f"{what} pass {passes}/{passes}")
            try:
                pass_radius = model.radius_for(target_feed * feed_share).value
            except FormingError:
                continue  # so light that it springs back straight: skipped, as a light first pass is
        try:
            feed, explanation = _feed_for(draft, pass_radius, rcol, label, figure)
        except BlockError:
            if k == passes:
                raise
            continue  # a first pass so light that it would spring back straight is skipped
        forward = k % 2 == 1
        roll, other = ("X2", "X1") if forward else ("X1", "X2")
        draft.move(col, canon.RAPID, {other: 0.0, roll: feed}, origin=f"{label}: {roll} up", explain=explanation,
                   adjust=_band(draft, roll, feed, pass_radius, measuring and k < passes))
        target = finish if forward else start
        draft.move(col, canon.FEED, {"Z": target}, feed=rate, origin=f"{label}", explain=explanation)
    _rolls_down(draft, col, f"{what}: side rolls down")
    if draft.at("Z") != finish:
        draft.move(col, canon.RAPID, {"Z": finish}, origin=f"{what}: to the end of its span")
    draft.add_segment(col, Segment(block.line, block.column(col), "G72", radius, start, finish, feed, passes, figure))
