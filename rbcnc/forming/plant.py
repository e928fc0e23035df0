"""The plant: forming physics for the simulated machine, independent of the prior.

The compiler turns radii into feeds with the *prior* (bilinear hardening, the
profile bent to the circle through the pinch and the side roll, a rigid
machine, nominal data).  A real machine does not bend like that, and a
simulator that formed parts with the prior's own physics could never show a
model error.  The plant forms them with other physics (docs/forming.md, "The
plant"):

- **Swift hardening**, σ = K·(ε0 + εp)ⁿ with K = σy/ε0ⁿ (so it yields at σy),
  per material from the library (``swift_n``, ``swift_e0``);
- **the loaded shape is not a circle**: the profile is clamped at the pinch and
  loaded by the side roll, so the moment falls linearly from M0 at the pinch to
  0 at the side roll.  A point takes its largest curvature κ0 at the pinch and
  unloads elastically on its way out, κ(x) = κ0 − (M0 − M(x))/EI; the side roll's
  deflection ∫κ(x)(L − x)dx must equal the circle's L²/(2R_geo), which gives
  κ0 − M0/(3EI) = 1/R_geo;
- **frame compliance**: the side roll backs off under the bending force
  F = M0/L by F/k (the profile's ``simulation.side_roll_stiffness``);
- **piece-to-piece scatter** of the yield stress (a factor per piece).

Unloading is elastic: the finished curvature is κ0 − M0/EI.  The moment is
integrated over the section's bands as fibres, with the neutral axis from
force balance.  Everything is tabulated once per section, material and yield
factor, so a part's thousand points (and a thousand parts) cost a table look-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from .geometry import RollGeometry, contact_distance, contact_radius
from .materials import Material
from .sections import Section
from .solve import root

FIBRES = 400  # across the depth


def swift_stress(strain: Any, modulus: float, yield_stress: float, n: float, e0: float) -> Any:
    """Uniaxial stress (MPa) at total strain ``strain`` (numpy array): elastic to σy,
    then Swift, σ = K·(ε0 + εp)ⁿ with εp = |ε| − σ/E, solved by Newton."""
    import numpy as np

    e = np.abs(strain)
    sigma = modulus * e
    plastic = e > yield_stress / modulus
    if np.any(plastic):
        k = yield_stress / e0**n
        ep = e[plastic]
        s = np.full(ep.shape, yield_stress)
        for _ in range(30):
            inner = np.maximum(e0 + ep - s / modulus, e0)
            f = s - k * inner**n
            df = 1 + k * n * inner ** (n - 1) / modulus
            step = f / df
            s = s - step
            if np.max(np.abs(step)) < 1e-9 * yield_stress:
                break
        sigma[plastic] = s
    return np.sign(strain) * sigma


@dataclass(frozen=True, slots=True)
class PlantState:
    """One bend on the plant, at one side-roll feed."""

    feed: float  # commanded, mm
    effective_feed: float  # after the frame gave way, mm
    pinch_curvature: float  # κ0, 1/mm
    moment: float  # M0 at the pinch, N·mm
    finished_curvature: float  # 1/mm (0: springs back straight)
    side_roll_force: float  # N, normal to the profile at the side roll
    drive_force: float  # N: the work of bending per mm of profile fed


class Plant:
    """The plant for one section and material on one machine."""

    def __init__(self, rolls: RollGeometry, section: Section, material: Material, stiffness: float,
                 yield_factor: float = 1.0, pinch_share: float = 1 / 3) -> None:
        import numpy as np

        self.np = np
        self.rolls = rolls
        self.section = section
        self.material = material
        self.stiffness = stiffness  # N/mm
        # κ0 − share·M0/EI = 1/R_geo: 1/3 for the clamped cantilever; the benches vary it (another loaded shape)
        self.pinch_share = pinch_share
        self.yield_stress = material.yield_stress * yield_factor
        self.ei = material.modulus * section.inertia  # N·mm²
        ys, areas = [], []
        depth = section.depth
        for y0, y1, width in section.bands:
            count = max(2, int(math.ceil((y1 - y0) / depth * FIBRES)))
            edges = np.linspace(y0, y1, count + 1)
            ys.append((edges[1:] + edges[:-1]) / 2)
            areas.append(np.diff(edges) * width)
        self.fibre_y = np.concatenate(ys)
        self.fibre_area = np.concatenate(areas)
        self.elastic_curvature = self.yield_stress / material.modulus / max(section.centroid, depth - section.centroid)
        self._table()

    # ------------------------------------------------------------------ the moment-curvature law
    def _stress(self, kappa: float, axis: float) -> Any:
        m = self.material
        return swift_stress(kappa * (self.fibre_y - axis), m.modulus, self.yield_stress, m.swift_n, m.swift_e0)

    def moment(self, kappa: float) -> float:
        """M(κ), N·mm, with the neutral axis where the axial force vanishes."""
        np = self.np
        axis = self.section.centroid
        scale = self.yield_stress * float(np.sum(self.fibre_area))

        def force(a: float) -> float:
            return float(np.sum(self._stress(kappa, a) * self.fibre_area))

        if abs(force(axis)) > 1e-9 * scale:
            axis = root(force, 0.0, self.section.depth, xtol=1e-9)
        return float(np.sum(self._stress(kappa, axis) * (self.fibre_y - axis) * self.fibre_area))

    def _table(self) -> None:
        np = self.np
        k_e = self.elastic_curvature
        top = max(2.0 / (self.rolls.upper_diameter / 2 + self.section.depth / 2), 40 * k_e)
        kappas = np.concatenate([[0.0], np.geomspace(k_e * 0.2, top, 180)])
        moments = np.array([self.moment(k) if k > 0 else 0.0 for k in kappas])
        self.kappas, self.moments = kappas, moments
        # dissipated work per unit length up to κ: ∫M dκ − M²/(2EI), for the drive
        work = np.concatenate([[0.0], np.cumsum((moments[1:] + moments[:-1]) / 2 * np.diff(kappas))])
        self.work = np.maximum(work - moments**2 / (2 * self.ei), 0.0)

    def _m(self, kappa: Any) -> Any:
        return self.np.interp(kappa, self.kappas, self.moments)

    # ------------------------------------------------------------------ a bend
    def state(self, feed: float) -> PlantState:
        """Bend at side-roll feed ``feed``: the pinch curvature with the frame's give."""
        if feed <= 0:
            return PlantState(feed, feed, 0.0, 0.0, 0.0, 0.0, 0.0)
        depth = self.section.depth
        effective = feed
        kappa0 = 1.0 / contact_radius(feed, depth, self.rolls)
        m0 = 0.0
        for _ in range(60):  # a contraction: dM/dκ/(3EI) <= 1/3, and the frame's give is small
            m0 = float(self._m(kappa0))
            span = contact_distance(effective, self.rolls)
            effective = max(feed - m0 / span / self.stiffness, 1e-9)
            geometric = 1.0 / contact_radius(effective, depth, self.rolls)
            new = geometric + self.pinch_share * m0 / self.ei
            if abs(new - kappa0) <= 1e-13:
                kappa0 = new
                break
            kappa0 = new
        m0 = float(self._m(kappa0))
        finished = kappa0 - m0 / self.ei
        if kappa0 <= self.elastic_curvature:
            finished = 0.0
        span = contact_distance(effective, self.rolls)
        work = float(self.np.interp(kappa0, self.kappas, self.work))
        return PlantState(feed, effective, kappa0, m0, max(finished, 0.0), m0 / span, work)

    def finished_for_feeds(self, feeds: Any) -> Any:
        """Finished curvature for an array of feeds (a table over the travel, interpolated)."""
        np = self.np
        grid, finished = self._feed_table()
        return np.interp(feeds, grid, finished, left=0.0)

    def _feed_table(self) -> tuple[Any, Any]:
        cached = getattr(self, "_feeds", None)
        if cached is None:
            np = self.np
            grid = np.concatenate([[0.0], np.geomspace(1e-3, self.rolls.travel * 1.05, 400)])
            finished = np.array([self.state(d).finished_curvature for d in grid])
            cached = self._feeds = (grid, finished)
        return cached


@lru_cache(maxsize=64)
def plant_for(rolls: RollGeometry, section: Section, material: Material, stiffness: float,
              yield_factor: float = 1.0) -> Plant:
    """The plant, built once per machine, section, material and yield factor."""
    return Plant(rolls, section, material, stiffness, yield_factor)
