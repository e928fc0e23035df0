"""The bent part against its drawing: ``verify PART.rbp --against DRAWING.dxf``.

The simulated finished centre line of the part (the stock less the handling
allowances) is sampled every millimetre along its length, as is the drawing's;
the two are brought together by the best rigid motion (least squares, Kabsch:
no scaling, no mirroring) and the distance between corresponding points is the
deviation — its maximum and RMS for the whole part and for each of the
drawing's segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .part import Segment, centre_line

STEP = 1.0  # mm between compared points


@dataclass(slots=True)
class Deviation:
    max_mm: float
    rms_mm: float

    def to_json(self) -> dict[str, float]:
        return {"max_deviation_mm": self.max_mm, "rms_deviation_mm": self.rms_mm}


@dataclass(slots=True)
class Comparison:
    part: Deviation
    segments: list[tuple[Segment, Deviation]] = field(default_factory=list)
    limit_mm: float = 0.0
    start: float = 0.0  # where on the stock the drawn part begins, mm
    drawn: Any = None  # (n, 2) the drawing's points
    formed: Any = None  # (n, 2) the formed part's, moved onto the drawing

    @property
    def ok(self) -> bool:
        return self.part.max_mm <= self.limit_mm

    def to_json(self) -> dict[str, Any]:
        return {**self.part.to_json(), "limit_mm": self.limit_mm, "ok": self.ok, "part_starts_at_mm": self.start,
                "segments": [{"index": i, "kind": s.kind, "radius": s.radius, "length": s.length,
                              "handles": list(s.handles), **d.to_json()}
                             for i, (s, d) in enumerate(self.segments, 1)]}


def default_limit(segments: list[Segment], tolerance_pct: float) -> float:
    """TOLERANCE applied to the part's size: the percentage of its bounding box's diagonal."""
    _, points = centre_line(segments, 5.0)
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    return tolerance_pct / 100.0 * math.hypot(max(xs) - min(xs), max(ys) - min(ys))


def compare(part: Any, segments: list[Segment], stock: float, leading: float, trailing: float,
            limit_mm: float) -> Comparison:
    """``part``: the simulated FormedPart; the drawn part starts ``leading`` mm into the stock
    (centred on it when the stock is not the part plus the two allowances)."""
    import numpy as np

    developed = sum(s.length for s in segments)
    start = leading if abs(stock - developed - leading - trailing) <= 1.0 else (stock - developed) / 2
    s_values, points = centre_line(segments, STEP)
    s_drawn = np.array(s_values)
    drawn = np.array(points)
    formed = np.column_stack([np.interp(start + s_drawn, part.s, part.x), np.interp(start + s_drawn, part.s, part.y)])
    moved = _rigid_fit(formed, drawn)
    distance = np.hypot(*(moved - drawn).T)
    result = Comparison(_stats(distance), limit_mm=limit_mm, start=start, drawn=drawn, formed=moved)
    at = 0.0
    for segment in segments:
        mask = (s_drawn >= at - 1e-9) & (s_drawn <= at + segment.length + 1e-9)
        result.segments.append((segment, _stats(distance[mask])))
        at += segment.length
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
    from rbcnc import figures

    figures.image_format(out)
    plt = figures.pyplot()
    fig, ax = plt.subplots(figsize=(10, 6))
    drawn, formed = comparison.drawn, comparison.formed
    ax.plot(drawn[:, 0], drawn[:, 1], "--", color="grey", label="drawing (centre line)")
    ax.plot(formed[:, 0], formed[:, 1], "-", color="C0", label="formed part (simulated, best fit)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    verdict = "within" if comparison.ok else "NOT within"
    ax.set_title(f"{title}: max deviation {comparison.part.max_mm:.3f} mm, RMS {comparison.part.rms_mm:.3f} mm "
                 f"({verdict} {comparison.limit_mm:.2f} mm)", fontsize=10)
    ax.legend()
    ax.grid(True, alpha=0.3)
    return figures.save(fig, out)
