"""Capability over many parts: ``verify PROG --parts N``.

A quality engineer does not ask whether one part is good but how many will be.
The machine's motion does not depend on the piece, so the program runs once on
the simulated machine and each material point keeps the side-roll feed that
bent it; what changes from piece to piece is the material (its yield, with the
scatter: the material's own by default).  The finished curvature is tabulated
at a few yield factors and interpolated for each of the N pieces; the N
contours and every segment's least-squares circle are computed at once with
numpy.  Per segment: the mean and standard deviation of the radius error, the
share within TOLERANCE and Cpk; for the part, its yield (the share of parts
with every segment within tolerance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rbcnc.interp.compile import Compiled
from rbcnc.machine.sim import SimulatedMachine, Workpiece

GRID = 9  # yield factors the finished curvature is tabulated at


@dataclass(slots=True)
class SegmentCapability:
    line: int
    kind: str
    target_radius: float
    errors: Any  # numpy array of radius errors, % (nan: springs back straight)
    ok: Any  # numpy bool array

    def summary(self, tolerance: float) -> dict[str, Any]:
        import numpy as np

        finite = self.errors[np.isfinite(self.errors)]
        mean = float(np.mean(finite)) if len(finite) else None
        sd = float(np.std(finite, ddof=1)) if len(finite) > 1 else None
        cpk = None
        if mean is not None and sd:
            cpk = min(tolerance - mean, mean + tolerance) / (3 * sd)
        return {"line": self.line, "kind": self.kind, "target_radius": self.target_radius,
                "mean_error_pct": mean, "sd_error_pct": sd, "within_pct": 100.0 * float(np.mean(self.ok)),
                "cpk": cpk}


@dataclass(slots=True)
class Capability:
    parts: int
    scatter_pct: float
    physics: str
    tolerance: float
    segments: list[SegmentCapability] = field(default_factory=list)
    part_ok: Any = None  # numpy bool array: every segment of that part within tolerance

    @property
    def part_yield_pct(self) -> float:
        import numpy as np

        return 100.0 * float(np.mean(self.part_ok))

    def capable(self, min_cpk: float) -> bool:
        """Every bent segment's Cpk at least ``min_cpk``."""
        cpks = [s.summary(self.tolerance)["cpk"] for s in self.segments if s.target_radius > 0]
        return all(c is not None and c >= min_cpk for c in cpks) and bool(self.part_ok.all() or cpks)

    def to_json(self) -> dict[str, Any]:
        return {"parts": self.parts, "scatter_pct": self.scatter_pct, "physics": self.physics,
                "tolerance_pct": self.tolerance, "part_yield_pct": self.part_yield_pct,
                "segments": [s.summary(self.tolerance) for s in self.segments]}


class CapabilityError(ValueError):
    """A program whose parts cannot be simulated (the message says why)."""


def simulate_parts(compiled: Compiled, parts: int, scatter_pct: float | None = None, seed: int | None = None,
                   physics: str = "plant", factors: Any = None) -> Capability:
    """N pieces of ``compiled``'s part, each with its own yield (``factors``: the pieces' yield
    factors, else drawn from the scatter)."""
    import numpy as np

    from rbcnc.forming.plant import plant_for

    setup = compiled.setup
    if compiled.errors or setup is None or not compiled.ops:
        raise CapabilityError(f"{compiled.path} does not pass the checker: nothing to simulate")
    material, section, stock = setup.piece()
    scatter = material.scatter_pct if scatter_pct is None else scatter_pct
    profile = setup.machine
    machine = SimulatedMachine(profile, Workpiece(stock, section, material, physics))
    result = machine.run(compiled.ops)
    if result.problem is not None or machine.forming is None:
        raise CapabilityError(f"the simulated machine stopped: {result.problem.message if result.problem else '?'}")
    forming = machine.forming
    if factors is None:
        factors = 1.0 + scatter / 100.0 * np.random.default_rng(seed).standard_normal(parts)
    factors = np.asarray(factors, dtype=float)
    parts = len(factors)
    low, high = float(factors.min()), float(factors.max())
    grid = np.linspace(low, high, GRID) if high > low else np.array([low])
    rows = []
    for factor in grid:
        piece = Workpiece(stock, section, _scaled(material, float(factor)), physics)
        if physics == "plant":
            rows.append(plant_for(profile.rolls, section, piece.material, profile.side_roll_stiffness)
                        .finished_for_feeds(forming.feed))
        else:
            rows.append(forming.prior_curvature(piece.material))
    table = np.array(rows)  # GRID × points
    if len(grid) == 1:
        curvature = np.repeat(table, parts, axis=0)
    else:
        where = np.clip(np.searchsorted(grid, factors) - 1, 0, len(grid) - 2)
        share = ((factors - grid[where]) / (grid[where + 1] - grid[where]))[:, None]
        curvature = table[where] * (1 - share) + table[where + 1] * share  # parts × points
    s = forming.s
    x, y = _contours(s, curvature)
    capability = Capability(parts, scatter, physics, setup.tolerance)
    part_ok = np.ones(parts, dtype=bool)
    for segment in compiled.segments:
        radius, bow = _fit(s, x, y, segment.start, segment.end)
        if segment.target_radius == 0:
            ok = bow <= profile.straight_sagitta
            errors = np.full(parts, np.nan)
        else:
            errors = 100.0 * (radius - segment.target_radius) / segment.target_radius
            ok = np.isfinite(errors) & (np.abs(errors) <= setup.tolerance)
        capability.segments.append(SegmentCapability(segment.line, segment.kind, segment.target_radius, errors, ok))
        part_ok &= ok
    capability.part_ok = part_ok
    return capability


def _scaled(material: Any, factor: float) -> Any:
    from dataclasses import replace

    return replace(material, yield_stress=material.yield_stress * factor)


def _contours(s: Any, curvature: Any) -> tuple[Any, Any]:
    """The centre lines of many parts at once (rows of ``curvature``): as forming/geometry.contour."""
    import numpy as np

    ds = np.diff(s)
    zero = np.zeros((curvature.shape[0], 1))
    theta = np.concatenate([zero, np.cumsum((curvature[:, 1:] + curvature[:, :-1]) / 2 * ds, axis=1)], axis=1)
    cos, sin = np.cos(theta), np.sin(theta)
    x = np.concatenate([zero, np.cumsum((cos[:, 1:] + cos[:, :-1]) / 2 * ds, axis=1)], axis=1)
    y = np.concatenate([zero, np.cumsum((sin[:, 1:] + sin[:, :-1]) / 2 * ds, axis=1)], axis=1)
    return x, y


def _fit(s: Any, x: Any, y: Any, start: float, end: float, trim: float = 0.05) -> tuple[Any, Any]:
    """Per part: the least-squares (Kåsa) circle radius through the segment's points
    (ends trimmed, as FormedPart.radius_between) and its bow over the chord."""
    import numpy as np

    span = end - start
    mask = (s >= start + trim * span) & (s <= end - trim * span)
    whole = (s >= start) & (s <= end)
    px, py = x[:, whole], y[:, whole]
    dx, dy = px[:, -1] - px[:, 0], py[:, -1] - py[:, 0]
    chord = np.hypot(dx, dy)
    bow = np.max(np.abs((px - px[:, :1]) * dy[:, None] - (py - py[:, :1]) * dx[:, None]), axis=1) / np.maximum(chord, 1e-12)
    u = x[:, mask] - x[:, mask].mean(axis=1, keepdims=True)
    v = y[:, mask] - y[:, mask].mean(axis=1, keepdims=True)
    if u.shape[1] < 3:
        return np.full(x.shape[0], np.inf), bow
    one = np.ones_like(u)
    a = np.stack([np.stack([(u * u).sum(1), (u * v).sum(1), u.sum(1)], -1),
                  np.stack([(u * v).sum(1), (v * v).sum(1), v.sum(1)], -1),
                  np.stack([u.sum(1), v.sum(1), one.sum(1)], -1)], 1)
    rhs = -(u * u + v * v)
    b = np.stack([(rhs * u).sum(1), (rhs * v).sum(1), rhs.sum(1)], -1)
    with np.errstate(all="ignore"):
        try:
            d, e, f = np.linalg.solve(a, b[..., None])[..., 0].T
        except np.linalg.LinAlgError:
            return np.full(x.shape[0], np.inf), bow
        radius_sq = d * d / 4 + e * e / 4 - f
        radius = np.where((radius_sq > 0) & np.isfinite(radius_sq), np.sqrt(np.abs(radius_sq)), np.inf)
    radius = np.where((radius > 1e7) | (bow < 1e-6), np.inf, radius)
    return radius, bow


def plot(capability: Capability, out: str, title: str) -> str:
    """Histograms of each bent segment's radius error, with the tolerance."""
    import numpy as np

    from rbcnc.report import figures

    figures.image_format(out)
    plt = figures.pyplot()
    bent = [s for s in capability.segments if s.target_radius > 0]
    fig, axes = plt.subplots(len(bent) or 1, 1, figsize=(8, 2.4 * max(len(bent), 1)), squeeze=False)
    tol = capability.tolerance
    for ax, segment in zip(axes[:, 0], bent):
        errors = segment.errors[np.isfinite(segment.errors)]
        ax.hist(errors, bins=40, color="C0")
        for edge in (-tol, tol):
            ax.axvline(edge, color="C3", linestyle="--")
        summary = segment.summary(tol)
        cpk = "—" if summary["cpk"] is None else f"{summary['cpk']:.2f}"
        ax.set_title(f"line {segment.line} {segment.kind} R{segment.target_radius:g}: "
                     f"{summary['within_pct']:.1f} % within ±{tol:g} %, Cpk {cpk}", fontsize=9)
        ax.set_xlabel("radius error (%)")
    fig.suptitle(f"{title}: {capability.parts} parts, yield {capability.part_yield_pct:.1f} % "
                 f"({capability.physics} physics, {capability.scatter_pct:g} % yield scatter)", fontsize=10)
    fig.tight_layout()
    return figures.save(fig, out)


def describe(value: float | None, digits: int = 3) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"
