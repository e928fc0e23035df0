"""From a chained centre line to the part's segments: straights and constant-radius arcs.

Lines in a row become one straight, arcs on one circle one arc; a run of
spline or ellipse points (variable curvature) — and a run of short straights
that turn at their joints, which is how CAM programs, Inkscape and rbcnc's own
export draw a curve — becomes the fewest constant-radius stretches that keep the centre line within the tolerance of
the drawing (greedy: each stretch as long as a circle through its points stays
within it).  The machine bends one way: a part whose arcs turn both ways is a
:class:`~rbcnc.drawing.reader.DrawingError` (turn the profile over between two
programs); one whose arcs all turn right is mirrored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .reader import Drawing, DrawingError, Piece

STRAIGHT_RADIUS = 1e6  # mm: a fitted stretch flatter than this is straight
FLATTENED_PIECE = 50.0  # mm: straights shorter than this, three or more in a row that turn, draw a curve
FLATTENED_TURN = math.radians(0.01)  # a joint turning more than this is a curve's, not a straight's


@dataclass(frozen=True, slots=True)
class Segment:
    kind: str  # "straight", "arc", or "clothoid" (the curvature changing evenly from 1/radius to 1/end_radius)
    length: float  # mm along the centre line
    radius: float  # mm (0 for a straight; a clothoid's at its start, 0: straight there)
    turn: int  # +1 left, -1 right, 0 straight
    handles: tuple[str, ...]
    source: str  # the DXF entity types
    end_radius: float = 0.0  # a clothoid's radius at its end (0: straight there)

    @property
    def sweep_deg(self) -> float:
        if self.kind == "clothoid":
            return math.degrees(self.length * (_curvature(self.radius) + _curvature(self.end_radius)) / 2)
        return math.degrees(self.length / self.radius) if self.radius else 0.0


def _curvature(radius: float) -> float:
    return 1.0 / radius if radius else 0.0


CLOTHOID_LEAST = 3  # arcs in a row that one changing radius (G72 R K) may stand for
FINE = 100  # a changing curve's arcs, before they merge into changing radii: this much tighter than the tolerance


def _clothoids(found: list[Segment], tolerance: float) -> list[Segment]:
    """Runs of arcs whose curvature changes evenly along them (a spiral, an ellipse's or a spline's stretches)
    become one changing radius each (a clothoid, G72 R… K…) where its centre line keeps within half the tolerance
    of theirs: each run as long as that holds (found by bisection), at least CLOTHOID_LEAST arcs."""
    import numpy as np

    out: list[Segment] = []
    index = 0
    while index < len(found):
        low, high, best = index + CLOTHOID_LEAST, len(found), None
        while low <= high:
            middle = (low + high) // 2
            fitted = _clothoid_fit(found[index:middle], tolerance / 2, np)
            if fitted is not None:
                best, low = (middle, fitted), middle + 1
            else:
                high = middle - 1
        if best is None:
            out.append(found[index])
            index += 1
            continue
        end, fitted = best
        out.append(fitted)
        index = end
    return out


def _clothoid_fit(run: list[Segment], tolerance: float, np: Any) -> Segment | None:
    """The one clothoid for ``run`` (arcs turning one way), or None where none keeps within ``tolerance``."""
    if len(run) < CLOTHOID_LEAST or any(s.kind != "arc" for s in run) or len({s.turn for s in run}) != 1:
        return None
    lengths = np.array([s.length for s in run])
    kappa = np.array([1.0 / s.radius for s in run])
    total = float(lengths.sum())
    middles = np.cumsum(lengths) - lengths / 2
    # the even change of curvature that turns as far and as evenly (least squares, weighted by length)
    weights = lengths / total
    mean_s, mean_k = float(np.sum(weights * middles)), float(np.sum(weights * kappa))
    spread = float(np.sum(weights * (middles - mean_s) ** 2))
    slope = float(np.sum(weights * (middles - mean_s) * (kappa - mean_k)) / spread) if spread > 0 else 0.0
    start = mean_k - slope * mean_s
    end = start + slope * total
    if start < -1e-9 or end < -1e-9:
        return None
    start, end = max(start, 0.0), max(end, 0.0)
    sample = np.linspace(0.0, total, max(64, 4 * len(run)))
    drawn, _ = _chained(kappa, lengths, sample, 0.0, 0.0, 0.0)
    pieces = 64
    piece_lengths = np.full(pieces, total / pieces)
    piece_kappa = start + (end - start) * (np.arange(pieces) + 0.5) / pieces
    bent, _ = _chained(piece_kappa, piece_lengths, sample, 0.0, 0.0, 0.0)
    if float(np.max(np.hypot(*(bent - drawn).T))) > tolerance:
        return None
    handles = tuple(dict.fromkeys(h for s in run for h in s.handles))
    source = "+".join(dict.fromkeys(part for s in run for part in s.source.split("+")))
    return Segment("clothoid", total, 1.0 / start if start > 0 else 0.0, run[0].turn, handles, source,
                   1.0 / end if end > 0 else 0.0)


def _flattened(pieces: list[Piece]) -> set[int]:
    """The indices of the straights that draw a curve: runs of three or more short ones whose joints turn
    (a curve flattened into a polyline); a straight drawn as short pieces in a line stays a straight."""
    marked: set[int] = set()
    index = 0
    while index < len(pieces):
        end = index
        while end < len(pieces) and pieces[end].center is None and not pieces[end].free \
                and pieces[end].length < FLATTENED_PIECE:
            end += 1
        if end - index >= 3:
            turns = [abs((b.heading_at_start() - a.heading_at_end() + math.pi) % (2 * math.pi) - math.pi)
                     for a, b in zip(pieces[index:end], pieces[index + 1:end])]
            if max(turns) > FLATTENED_TURN:
                marked.update(range(index, end))
        index = max(end, index + 1)
    return marked


def segments(drawing: Drawing, tolerance_mm: float = 0.2) -> list[Segment]:
    """The part's segments in chain order, their turns all left (+1) or straight."""
    found: list[Segment] = []
    run: list[Piece] = []
    curve = _flattened(drawing.pieces)

    def flush_run() -> None:
        if run:
            whole = len(run) == len(drawing.pieces)  # the run is the whole part: its start may move too
            arcs = _refined(run, _fit_free(run, tolerance_mm), whole)
            # a curve whose curvature changes (an ellipse, a spline, a sampled polyline): fine arcs (a hundredth of
            # the tolerance) merged into changing radii (G72 R… K…) where those keep within half of it; taken when
            # they are no more than one segment more than constant arcs (an ellipse's quarter: 7 against 6, rolled
            # in 1.02x one pass's time against 1.21x: no ramp between constant radii to slow the profile)
            changing = _clothoids(_refined(run, _fit_free(run, tolerance_mm / FINE), whole), tolerance_mm)
            found.extend(changing if len(changing) <= len(arcs) + 1 else arcs)
            run.clear()

    for number, piece in enumerate(drawing.pieces):
        if piece.free or number in curve:
            run.append(piece)
            continue
        flush_run()
        if piece.center is None:
            segment = Segment("straight", piece.length, 0.0, 0, (piece.handle,), piece.kind)
        else:
            segment = Segment("arc", piece.length, piece.radius, 1 if piece.sweep > 0 else -1, (piece.handle,),
                              piece.kind)
        found.append(segment)
    flush_run()
    merged = _clothoids(_merge(found), tolerance_mm)
    turns = {s.turn for s in merged if s.turn}
    if turns == {-1}:
        merged = [Segment(s.kind, s.length, s.radius, 1 if s.turn else 0, s.handles, s.source, s.end_radius)
                  for s in merged]
    elif len(turns) == 2:
        first_left = next(s for s in merged if s.turn == 1)
        first_right = next(s for s in merged if s.turn == -1)
        raise DrawingError(f"{drawing.path}: the part bends both ways ({first_left.source} {first_left.handles[0]} "
                           f"turns left, {first_right.source} {first_right.handles[0]} right): a four-roll machine "
                           "bends one way; split it into two programs and turn the profile over between them")
    return merged


def on_neutral_axis(found: list[Segment], section: Any, contour: str, path: str) -> list[Segment]:
    """The segments of the centre line when the drawing shows a face (``contour`` inner or
    outer): each arc's radius moved by the neutral axis' distance from that face, its
    length following its sweep; straights stay."""
    if contour == "centre":
        return found
    shift = section.centroid if contour == "inner" else -(section.depth - section.centroid)
    adjusted = []
    for s in found:
        if s.kind == "clothoid":  # both ends moved; the length follows the sweep at the neutral axis
            ends = [radius + shift if radius else 0.0 for radius in (s.radius, s.end_radius)]
            if any(0 < radius <= section.depth / 2 for radius in ends):
                raise DrawingError(f"{path}: the curve of {s.source} {s.handles[0]} is tighter than the section itself")
            sweep = s.length * (_curvature(s.radius) + _curvature(s.end_radius)) / 2
            length = 2 * sweep / (_curvature(ends[0]) + _curvature(ends[1]))
            adjusted.append(Segment(s.kind, length, ends[0], s.turn, s.handles, s.source, ends[1]))
            continue
        if s.kind != "arc":
            adjusted.append(s)
            continue
        radius = s.radius + shift
        if radius <= section.depth / 2:
            raise DrawingError(f"{path}: the arc of {s.source} {s.handles[0]} (R{s.radius:g} on the {contour} face) "
                               "is tighter than the section itself")
        adjusted.append(Segment(s.kind, s.length / s.radius * radius, radius, s.turn, s.handles, s.source))
    return adjusted


def _merge(found: list[Segment]) -> list[Segment]:
    out: list[Segment] = []
    for segment in found:
        if out:
            last = out[-1]
            same = last.kind == segment.kind == "straight" or (
                last.kind == segment.kind == "arc" and last.turn == segment.turn
                and abs(last.radius - segment.radius) <= 1e-6 * max(1.0, segment.radius))
            if same:
                handles = last.handles + tuple(h for h in segment.handles if h not in last.handles)
                source = last.source if segment.source in last.source.split("+") else f"{last.source}+{segment.source}"
                out[-1] = Segment(last.kind, last.length + segment.length, last.radius, last.turn, handles, source)
                continue
        out.append(segment)
    return out


def _fit_free(run: list[Piece], tolerance: float) -> list[Segment]:
    """Constant-radius stretches through a variable-curvature run of points."""
    points = [run[0].start] + [p.end for p in run]
    handles = tuple(dict.fromkeys(p.handle for p in run))
    source = "+".join(dict.fromkeys(p.kind for p in run))
    out: list[Segment] = []
    start = 0
    last = len(points) - 1
    while start < last:
        low, high = start + 1, last
        best = start + 1
        while low <= high:  # the longest stretch from start that one circle (or a line) holds
            middle = (low + high) // 2
            if _deviation(points[start:middle + 1]) <= tolerance:
                best, low = middle, middle + 1
            else:
                high = middle - 1
        stretch = points[start:best + 1]
        length = sum(math.dist(a, b) for a, b in zip(stretch, stretch[1:]))
        radius, turn = _circle(stretch)
        if radius is None or radius > STRAIGHT_RADIUS or _off_line(stretch) <= tolerance / 2:
            # a straight within half the tolerance is a straight (its points' noise is no radius to bend: a
            # straight leg of a sampled part read as R50 814 is beyond any machine's reach)
            out.append(Segment("straight", length, 0.0, 0, handles, source))
        else:
            out.append(Segment("arc", length, radius, turn, handles, source))
        start = best
    return out


REFINE_MOST = 60  # stretches: a run cut into more is left as fitted (each step of the fit costs them all)


def _refined(run: list[Piece], stretches: list[Segment], whole: bool) -> list[Segment]:
    """The stretches fitted together: their curvatures and lengths moved by least squares so that the chained
    centre line follows every point of the run (the stretches fitted one by one add up their heading errors: a
    quarter ellipse ended 0.59 mm from its drawing at a tolerance of 0.2 mm, 0.20 mm fitted together).  The
    run starts where it is drawn, along its first tangent (it continues the entity before it), and ends along
    its last one; a run that is the whole part may also move its start, as a rigid fit would.  A straight
    stretch stays straight.  Kept only when it is closer, bends the same way and keeps every stretch; else the
    stretches as fitted."""
    import numpy as np

    n = len(stretches)
    if n < 2 or n > REFINE_MOST:
        return stretches
    points = np.array([run[0].start] + [p.end for p in run], dtype=float)
    s_points = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    total = float(s_points[-1])
    signed = np.array([s.turn / s.radius if s.kind == "arc" else 0.0 for s in stretches])
    bent = np.nonzero(signed)[0]
    m = len(bent)
    if m == 0:
        return stretches
    lengths = np.array([s.length for s in stretches])
    lengths *= total / lengths.sum()
    start_heading, end_heading = run[0].heading_at_start(), run[-1].heading_at_end()
    x0, y0 = points[0]

    def unpack(params):
        kappa = np.zeros(n)
        kappa[bent] = params[:m]
        share = np.abs(params[m:m + n])
        return kappa, share * total / share.sum()

    def residuals(params):
        kappa, length = unpack(params)
        pose = params[m + n:] if whole else (x0, y0, start_heading)
        at, heading = _chained(kappa, length, s_points, *pose)
        ending = (heading - end_heading + math.pi) % (2 * math.pi) - math.pi
        return np.concatenate([(at - points).ravel(), [ending * total * (0.1 if whole else 1.0)]])

    params = np.concatenate([signed[bent], lengths] + ([[x0, y0, start_heading]] if whole else []))
    scale = np.concatenate([np.abs(signed[bent]), lengths] + ([[1.0, 1.0, 1e-3]] if whole else []))
    first = residuals(params)
    current = first
    for _ in range(15):  # Gauss-Newton, each step halved until it helps
        jacobian = np.empty((len(current), len(params)))
        for j in range(len(params)):
            moved = params.copy()
            moved[j] += 1e-6 * scale[j]
            jacobian[:, j] = (residuals(moved) - current) / (1e-6 * scale[j])
        step = np.linalg.lstsq(jacobian, -current, rcond=None)[0]
        factor = 1.0
        while factor > 1e-3 and np.sum(residuals(params + factor * step) ** 2) >= np.sum(current**2):
            factor /= 2
        if factor <= 1e-3:
            break
        params = params + factor * step
        current = residuals(params)
        if np.max(np.abs(factor * step) / scale) < 1e-9:
            break
    kappa, length = unpack(params)
    sweeps = np.degrees(np.abs(kappa[bent]) * length[bent])
    if np.any(np.sign(kappa[bent]) != np.sign(signed[bent])) or np.any(length < 1e-3 * total / n) \
            or np.any(1 / np.abs(kappa[bent]) > STRAIGHT_RADIUS) or np.any(sweeps < 0.01):
        return stretches  # it would bend a stretch the other way, straighten or drop one: not the drawing's shape

    def worst(values) -> float:
        return float(np.max(np.hypot(values[:-1:2], values[1:-1:2])))

    if worst(current) >= worst(first):
        return stretches
    return [Segment("arc", float(L), float(1 / abs(k)), int(np.sign(k)), s.handles, s.source) if k else
            Segment("straight", float(L), 0.0, 0, s.handles, s.source)
            for k, L, s in zip(kappa, length, stretches)]


def _chained(kappa, length, s, x0: float, y0: float, heading0: float):
    """Points at arc lengths ``s`` of constant-curvature stretches (0: straight) chained from (x0, y0) along
    ``heading0``, and the heading at the end."""
    import numpy as np

    edges = np.concatenate([[0.0], np.cumsum(length)])
    xs, ys, hs = [x0], [y0], [heading0]
    for k, L in zip(kappa, length):
        x, y, h = xs[-1], ys[-1], hs[-1]
        if k:
            xs.append(x + (math.sin(h + k * L) - math.sin(h)) / k)
            ys.append(y - (math.cos(h + k * L) - math.cos(h)) / k)
        else:
            xs.append(x + L * math.cos(h))
            ys.append(y + L * math.sin(h))
        hs.append(h + k * L)
    index = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(length) - 1)
    t = s - edges[index]
    k = np.asarray(kappa)[index]
    h = np.asarray(hs)[index]
    straight = k == 0
    safe = np.where(straight, 1.0, k)
    at = np.column_stack([
        np.asarray(xs)[index] + np.where(straight, t * np.cos(h), (np.sin(h + safe * t) - np.sin(h)) / safe),
        np.asarray(ys)[index] + np.where(straight, t * np.sin(h), -(np.cos(h + safe * t) - np.cos(h)) / safe)])
    return at, hs[-1]


def _circle(points: list[tuple[float, float]]) -> tuple[float | None, int]:
    """The circle through the first, middle and last points: (radius, turn), None when collinear."""
    a, b, c = points[0], points[len(points) // 2], points[-1]
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if len(points) < 3 or abs(cross) < 1e-12:
        return None, 0
    ab, bc, ca = math.dist(a, b), math.dist(b, c), math.dist(c, a)
    return ab * bc * ca / (2 * abs(cross)), 1 if cross > 0 else -1


def _deviation(points: list[tuple[float, float]]) -> float:
    """How far the points lie from the circle (or line) through the first, middle and last."""
    if len(points) < 3:
        return 0.0
    radius, _ = _circle(points)
    a, c = points[0], points[-1]
    if radius is None or radius > STRAIGHT_RADIUS:
        chord = math.dist(a, c) or 1e-12
        return max(abs((p[0] - a[0]) * (c[1] - a[1]) - (p[1] - a[1]) * (c[0] - a[0])) / chord for p in points)
    b = points[len(points) // 2]
    centre = _centre(a, b, c)
    return max(abs(math.dist(p, centre) - radius) for p in points)


def _off_line(points: list[tuple[float, float]]) -> float:
    """How far the points lie from the line through the first and last."""
    a, c = points[0], points[-1]
    chord = math.dist(a, c) or 1e-12
    return max(abs((p[0] - a[0]) * (c[1] - a[1]) - (p[1] - a[1]) * (c[0] - a[0])) / chord for p in points)


def _centre(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> tuple[float, float]:
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    ux = ((a[0] ** 2 + a[1] ** 2) * (b[1] - c[1]) + (b[0] ** 2 + b[1] ** 2) * (c[1] - a[1])
          + (c[0] ** 2 + c[1] ** 2) * (a[1] - b[1])) / d
    uy = ((a[0] ** 2 + a[1] ** 2) * (c[0] - b[0]) + (b[0] ** 2 + b[1] ** 2) * (a[0] - c[0])
          + (c[0] ** 2 + c[1] ** 2) * (b[0] - a[0])) / d
    return (ux, uy)


def centre_line(segments_: list[Segment], step: float = 1.0) -> tuple[list[float], list[tuple[float, float]]]:
    """The segments' centre line from the origin along +x, turning left: (arc lengths, points)."""
    s_values, points = [0.0], [(0.0, 0.0)]
    x = y = heading = s = 0.0
    for segment in segments_:
        count = max(1, int(math.ceil(segment.length / step)))
        ds = segment.length / count
        kappa = 1.0 / segment.radius if segment.radius else 0.0
        for piece in range(count):
            if segment.kind == "clothoid":  # the curvature at the piece's middle
                first, last = _curvature(segment.radius), _curvature(segment.end_radius)
                kappa = first + (last - first) * (piece + 0.5) / count
            if kappa:
                new_heading = heading + kappa * ds
                x += (math.sin(new_heading) - math.sin(heading)) / kappa
                y -= (math.cos(new_heading) - math.cos(heading)) / kappa
                heading = new_heading
            else:
                x += ds * math.cos(heading)
                y += ds * math.sin(heading)
            s += ds
            s_values.append(s)
            points.append((x, y))
    return s_values, points
