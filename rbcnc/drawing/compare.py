"""The bent part against its drawing: ``verify PART.rbp --against DRAWING.dxf``.

The reference is the drawing as drawn: its own entities (lines, arcs and
bulges exactly, splines and ellipses flattened by ezdxf to 2 µm), chained end
to end and sampled every millimetre of their length — never the segments the
importer fitted to them, so that an import's mistake cannot hide in its own
reference (an arc drawn as short straights read as one straight bar would be
compared with that bar).  A face contour is moved to the neutral axis along
each point's normal.  The simulated finished centre line of the part (the
stock less the handling allowances) is sampled at the same arc lengths; the
two are brought together by the best rigid motion (least squares, Kabsch: no
scaling), a mirror allowed (a part drawn turning left is the part the machine
bends turning right, seen from the other side), and the distance between corresponding points is the
deviation — its maximum and RMS for the whole part and for each of the
drawing's entities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .reader import Drawing

STEP = 1.0  # mm between compared points


@dataclass(slots=True)
class Deviation:
    max_mm: float
    rms_mm: float

    def to_json(self) -> dict[str, float]:
        return {"max_deviation_mm": self.max_mm, "rms_deviation_mm": self.rms_mm}


@dataclass(frozen=True, slots=True)
class Drawn:
    """One entity of the drawing, as the comparison reports it."""

    kind: str  # LINE, ARC, LWPOLYLINE, SPLINE, …
    handle: str
    length: float  # mm along the (neutral-axis) centre line


@dataclass(slots=True)
class Comparison:
    part: Deviation
    segments: list[tuple[Drawn, Deviation]] = field(default_factory=list)
    limit_mm: float = 0.0
    start: float = 0.0  # where on the stock the drawn part begins, mm
    drawn: Any = None  # (n, 2) the drawing's points
    formed: Any = None  # (n, 2) the formed part's, moved onto the drawing
    mirrored: bool = False  # the formed part was mirrored to lie on the drawing (it is drawn turning the other way)
    contour: str = "centre"  # what the drawing shows: its centre line, or the inner or outer face

    @property
    def ok(self) -> bool:
        return self.part.max_mm <= self.limit_mm

    def to_json(self) -> dict[str, Any]:
        return {**self.part.to_json(), "limit_mm": self.limit_mm, "ok": self.ok, "part_starts_at_mm": self.start,
                "reference": "the drawing's own entities", "mirrored": self.mirrored, "contour": self.contour,
                "entities": [{"index": i, "kind": s.kind, "handle": s.handle, "length": s.length, **d.to_json()}
                             for i, (s, d) in enumerate(self.segments, 1)]}


def default_limit(drawing: Drawing, tolerance_pct: float) -> float:
    """TOLERANCE applied to the part's size: the percentage of its drawn bounding box's diagonal."""
    points = [point for piece in drawing.pieces for point in piece.points(5.0)]
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    return tolerance_pct / 100.0 * math.hypot(max(xs) - min(xs), max(ys) - min(ys))


def drawn_line(drawing: Drawing, step: float, shift: float = 0.0) -> tuple[Any, Any, list[tuple[Drawn, Any]]]:
    """The drawing's chained entities sampled about every ``step`` mm: (arc lengths, points, and for each
    entity its run of sample indices).  ``shift`` moves every point that far along its normal towards the
    side the part bends to (a face drawn: onto the neutral axis)."""
    import numpy as np

    points: list[tuple[float, float]] = []
    owners: list[int] = []
    runs: list[tuple[str, str]] = []
    for piece in drawing.pieces:
        key = (piece.kind, piece.handle)
        if not runs or runs[-1] != key:
            runs.append(key)
        sampled = piece.points(step)
        if points:
            sampled = sampled[1:]  # the joint is the previous piece's last point
        points.extend(sampled)
        owners.extend([len(runs) - 1] * len(sampled))
    xy = np.array(points, dtype=float)
    if shift and len(xy) > 2:
        tangent = np.gradient(xy, axis=0)
        tangent /= np.maximum(np.hypot(tangent[:, 0], tangent[:, 1]), 1e-12)[:, None]
        left = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        turning = np.sum(tangent[:-1, 0] * tangent[1:, 1] - tangent[:-1, 1] * tangent[1:, 0])
        side = 1.0 if turning >= 0 else -1.0  # the part's bend: its centres lie to the left when it turns left
        xy = xy - left * side * shift  # the neutral axis lies away from the centres by ``shift`` from the inner face
    s_values = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    owner = np.array(owners[: len(xy)] or [0])
    entities = []
    for index, (kind, handle) in enumerate(runs):
        mask = owner == index
        if np.any(mask):
            where = np.nonzero(mask)[0]
            entities.append((Drawn(kind, handle, float(s_values[where[-1]] - s_values[max(where[0] - 1, 0)])), mask))
    return s_values, xy, entities


def compare(part: Any, drawing: Drawing, stock: float, leading: float, trailing: float, limit_mm: float,
            shift: float = 0.0, contour: str = "centre") -> Comparison:
    """``part``: the simulated FormedPart; the drawn part starts ``leading`` mm into the stock
    (centred on it when the stock is not the part plus the two allowances)."""
    import numpy as np

    s_drawn, drawn, entities = drawn_line(drawing, STEP, shift)
    developed = float(s_drawn[-1])
    start = leading if abs(stock - developed - leading - trailing) <= 1.0 else (stock - developed) / 2
    formed = np.column_stack([np.interp(start + s_drawn, part.s, part.x), np.interp(start + s_drawn, part.s, part.y)])
    moved = _rigid_fit(formed, drawn)
    distance = np.hypot(*(moved - drawn).T)
    mirror = _rigid_fit(formed * np.array([1.0, -1.0]), drawn)  # the same part seen from its other side
    mirrored_distance = np.hypot(*(mirror - drawn).T)
    mirrored = float(np.mean(mirrored_distance ** 2)) < float(np.mean(distance ** 2))
    if mirrored:
        moved, distance = mirror, mirrored_distance
    result = Comparison(_stats(distance), limit_mm=limit_mm, start=start, drawn=drawn, formed=moved,
                        mirrored=mirrored, contour=contour)
    for entity, mask in entities:
        result.segments.append((entity, _stats(distance[mask])))
    return result


def _stats(distance: Any) -> Deviation:
    import numpy as np

    if len(distance) == 0:
        return Deviation(0.0, 0.0)
    return Deviation(float(np.max(distance)), float(np.sqrt(np.mean(distance**2))))


def _rigid_fit(moving: Any, fixed: Any) -> Any:
    """``moving`` rotated and shifted onto ``fixed`` by least squares (Kabsch, a proper rotation)."""
    import numpy as np

    mc, fc = moving.mean(axis=0), fixed.mean(axis=0)
    h = (moving - mc).T @ (fixed - fc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, d]) @ u.T
    return (moving - mc) @ rotation.T + fc


def plot(comparison: Comparison, out: str, title: str) -> str:
    from rbcnc.report import figures

    figures.image_format(out)
    plt = figures.pyplot()
    fig, ax = plt.subplots(figsize=(10, 6))
    drawn, formed = comparison.drawn, comparison.formed
    shows = {"centre": "its centre line", "inner": "its inner face, moved to the neutral axis",
             "outer": "its outer face, moved to the neutral axis"}.get(comparison.contour, comparison.contour)
    ax.plot(drawn[:, 0], drawn[:, 1], "--", color="grey", label=f"drawing ({shows})")
    ax.plot(formed[:, 0], formed[:, 1], "-", color="C0",
            label="formed part (simulated, best fit" + (", mirrored)" if comparison.mirrored else ")"))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    verdict = "within" if comparison.ok else "NOT within"
    ax.set_title(f"{title}: max deviation {comparison.part.max_mm:.3f} mm, RMS {comparison.part.rms_mm:.3f} mm "
                 f"({verdict} {comparison.limit_mm:.2f} mm)", fontsize=10)
    ax.legend()
    ax.grid(True, alpha=0.3)
    return figures.save(fig, out)
