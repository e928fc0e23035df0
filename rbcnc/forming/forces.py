"""Bending forces from the prior: what a cycle asks of the side rolls and the drive.

The profile is clamped at the pinch and loaded by the exit-side roll, so the
moment at the pinch is the section's bending moment M at the loaded curvature
(the springback integration's), and the side roll pushes with
F = M / L, L the horizontal distance from the pinch to the side roll's centre
at that feed.  The upper roll drives the profile through the bend; per mm fed
it supplies the work the bend dissipates, W = ∫₀^κ M dκ − M²/(2EI) (the
plastic work: the elastic part springs back), so its torque is W times the
upper roll's radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

from .geometry import contact_distance, loaded_radius
from .springback import bend, interpolate, table_for

if TYPE_CHECKING:
    from .prior import Prior

STEPS = 48  # trapezoid steps of the work integral


@dataclass(frozen=True, slots=True)
class Forces:
    side_roll_force: float  # N, on the side roll
    drive_torque: float  # N·m, on the upper roll
    moment: float  # N·mm at the pinch

    @property
    def side_roll_force_kn(self) -> float:
        return self.side_roll_force / 1000.0


@lru_cache(maxsize=32768)
def forces(prior: Prior, feed: float) -> Forces:
    """The side-roll force and the drive torque of bending at side-roll ``feed`` (mm), remembered in this
    process (a language server compiles a program of thousands of radii again at every change)."""
    if feed <= 0:
        return Forces(0.0, 0.0, 0.0)
    section, material = prior.section, prior.material
    kappa = 1.0 / loaded_radius(feed, section.depth, prior.rolls)
    moment = bend(section, material, kappa).moment
    ei = material.modulus * section.inertia
    table = table_for(section, material)
    if kappa <= table.kappas[-1]:  # the work from the table (past its end: the integral, below)
        work = interpolate(table.kappas, table.work, kappa)
        torque = work * prior.rolls.upper_diameter / 2 / 1000.0
        return Forces(moment / contact_distance(feed, prior.rolls), torque, moment)
    work = 0.0
    previous_k, previous_m = 0.0, 0.0
    for step in range(1, STEPS + 1):
        k = kappa * step / STEPS
        m = bend(section, material, k).moment
        work += (m + previous_m) / 2 * (k - previous_k)
        previous_k, previous_m = k, m
    work = max(work - moment * moment / (2 * ei), 0.0)  # N·mm per mm = N
    torque = work * prior.rolls.upper_diameter / 2 / 1000.0  # N·mm -> N·m
    return Forces(moment / contact_distance(feed, prior.rolls), torque, moment)
