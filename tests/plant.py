"""A simulated bending plant whose physics differ from rbcnc's prior.

It shares no code with rbcnc.forming.  Where the prior has a bilinear material,
a circular loaded arc, a rigid machine and nominal data, this plant has:

- Swift hardening, σ = K·(ε0 + εp)^n, with its own E and yield;
- a loaded shape that is not a circular arc: the moment falls along the span
  from the pinch to the side roll, so the curvature concentrates at the pinch,
  and the side roll's deflection is the integral of that curvature;
- machine compliance: the side roll backs off under the bending force;
- a side-roll centre 1 mm from where the profile says;
- piece-to-piece yield scatter (1 % standard deviation by default) and
  measurement noise on the radius (0.05 % standard deviation by default).

Used by the curve tests and bench/curve_convergence.py.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import trapezoid  # (numpy's own is numpy 2's; rbcnc allows numpy 1.26)
from scipy.optimize import brentq


class Plant:
    def __init__(
        self,
        seed: int = 0,
        yield_scatter: float = 0.01,
        noise: float = 0.0005,
        depth: float = 40.0,
        flange: float = 20.0,
        wall: float = 2.0,
    ) -> None:
        self.rng = np.random.default_rng(seed)
        self.yield_scatter = yield_scatter
        self.noise = noise
        # the machine as built
        self.x0 = 191.0
        self.alpha = math.radians(25.0)
        self.side_radius = 52.0
        self.stiffness = 15_000.0  # N/mm of side-roll support
        self.moment_falloff = 0.015  # moment at the side roll / moment at the pinch = 1 - this
        # the material as delivered: Swift hardening
        self.modulus = 68_000.0
        self.swift_n = 0.10
        self.swift_prestrain = 0.01
        self.yield_nominal = 152.0
        # a Z section as fibres: flanges and web
        self.depth = depth
        y = (np.arange(800) + 0.5) / 800 * depth
        width = np.where((y < wall) | (y > depth - wall), flange, wall)
        self.fibre_y = y
        self.fibre_area = width * (depth / 800)
        centroid = np.sum(y * self.fibre_area) / np.sum(self.fibre_area)
        self.inertia = np.sum((y - centroid) ** 2 * self.fibre_area)
        self.centroid = centroid

    # ---------------------------------------------------------------- material
    def _stress(self, strain: np.ndarray, yield_stress: float) -> np.ndarray:
        eps_y = yield_stress / self.modulus
        n = self.swift_n
        eps0 = self.swift_prestrain  # σ = K (ε0 + εp)^n starts at σy when εp = 0
        K = yield_stress / eps0**n
        e = np.abs(strain)
        sigma = self.modulus * e
        plastic = e > eps_y
        if np.any(plastic):
            s = np.full(np.count_nonzero(plastic), yield_stress)
            ep = e[plastic]
            for _ in range(12):  # Newton on s = K (ε0 + e - s/E)^n
                inner = np.maximum(eps0 + ep - s / self.modulus, eps0)
                f = s - K * inner**n
                df = 1 + K * n * inner ** (n - 1) / self.modulus
                s = s - f / df
            sigma[plastic] = s
        return np.sign(strain) * sigma

    def _moment(self, kappa: float, yield_stress: float) -> float:
        def force(axis):
            return np.sum(self._stress(kappa * (self.fibre_y - axis), yield_stress) * self.fibre_area)

        axis = self.centroid
        if abs(force(axis)) > 1e-9:
            axis = brentq(force, 0.0, self.depth)
        stress = self._stress(kappa * (self.fibre_y - axis), yield_stress)
        return float(np.sum(stress * (self.fibre_y - axis) * self.fibre_area))

    # ---------------------------------------------------------------- machine
    def _geometric_radius(self, feed: float) -> float:
        c = self.depth / 2 + self.side_radius
        a = self.alpha
        return (self.x0**2 - 2 * self.x0 * feed * math.sin(a) + feed**2) / (2 * feed * math.cos(a)) - c

    def _bend(self, feed: float, yield_stress: float) -> float:
        """True finished radius of one piece bent at side-roll feed ``feed``."""
        return self._bend_and_force(feed, yield_stress)[0]

    def bend_with_force(self, feed: float, yield_factor: float = 1.0) -> tuple[float, float]:
        """(finished radius mm, side-roll force N at rest at ``feed``) of a piece of this yield, no noise:
        what a machine with torque feedback and a gauge would read (bench/first_part.py)."""
        return self._bend_and_force(feed, self.yield_nominal * yield_factor)

    def _bend_and_force(self, feed: float, yield_stress: float) -> tuple[float, float]:
        kappas = np.geomspace(1e-6, 2e-2, 160)
        moments = np.array([self._moment(k, yield_stress) for k in kappas])

        def curvature_at(moment):
            return np.interp(moment, moments, kappas)

        span_points = np.linspace(0.0, 1.0, 201)
        effective = feed
        for _ in range(20):  # compliance: the side roll backs off under the force
            radius = self._geometric_radius(effective)
            span = self.x0 - effective * math.sin(self.alpha)
            target = span * span / (2 * radius)  # the side roll's deflection over the span

            def deflection(m_pinch, span=span, target=target):
                m = m_pinch * (1 - self.moment_falloff * span_points)
                k = curvature_at(m)
                return trapezoid(k * (1 - span_points), span_points) * span * span - target

            m_pinch = brentq(deflection, 1e-6, moments[-1] * 0.999)
            force = m_pinch / span
            new_effective = feed - force / self.stiffness
            if abs(new_effective - effective) < 1e-9:
                break
            effective = new_effective
        k_pinch = float(curvature_at(m_pinch))
        finished = k_pinch - m_pinch / (self.modulus * self.inertia)
        return (math.inf if finished <= 0 else 1 / finished), force

    def bend(self, feed: float) -> float:
        """Bend a new piece at ``feed`` and measure its radius, as a shop would."""
        yield_stress = self.yield_nominal * (1 + self.yield_scatter * self.rng.standard_normal())
        radius = self._bend(feed, yield_stress)
        return radius * (1 + self.noise * self.rng.standard_normal())

    def true_radius(self, feed: float) -> float:
        """The radius of a nominal piece, without scatter or noise."""
        return self._bend(feed, self.yield_nominal)
