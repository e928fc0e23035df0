"""Springback of a section with bilinear hardening (forming.md).

Stress σ = E·ε up to σy, then σy + E_t·(ε − εy).  Under a loaded curvature κ
the strain is ε = κ·(y − y_n); the neutral axis y_n follows from force balance
∫σ dA = 0 and the moment is M = ∫σ·(y − y_n) dA.  Both integrals are exact:
over each band of the section the stress is piecewise linear in y, split where
|ε| = εy.  Unloading is elastic: κ_f = κ − M/(E·I).  For a rectangle this is
Gardiner's R0/Rf = (1 − E_t/E)·(1 − 3x + 4x³), x = R0·σy/(E·H).
"""

from __future__ import annotations

from dataclasses import dataclass

from .materials import Material
from .sections import Section
from .solve import root


def _band_force_moment(s0: float, s1: float, width: float, kappa: float, material: Material) -> tuple[float, float]:
    """∫σ ds and ∫σ·s ds over s0 … s1 (distance from the neutral axis), times width."""
    E, Et = material.modulus, material.hardening
    sy, ey = material.yield_stress, material.yield_strain
    limit = ey / kappa  # |s| beyond which the fibre has yielded
    offset = sy - Et * ey  # plastic stress: ±offset + Et·κ·s
    force = moment = 0.0
    # pieces: (-inf, -limit) compressive plastic, (-limit, limit) elastic, (limit, inf) tensile plastic
    for lo, hi, p, q in (
        (s0, min(s1, -limit), -offset, Et * kappa),
        (max(s0, -limit), min(s1, limit), 0.0, E * kappa),
        (max(s0, limit), s1, offset, Et * kappa),
    ):
        if hi <= lo:
            continue
        d1, d2, d3 = hi - lo, (hi * hi - lo * lo) / 2, (hi**3 - lo**3) / 3
        force += p * d1 + q * d2
        moment += p * d2 + q * d3
    return force * width, moment * width


def force_and_moment(section: Section, material: Material, kappa: float, axis: float) -> tuple[float, float]:
    force = moment = 0.0
    for y0, y1, width in section.bands:
        f, m = _band_force_moment(y0 - axis, y1 - axis, width, kappa, material)
        force += f
        moment += m
    return force, moment


@dataclass(frozen=True, slots=True)
class Bend:
    """The state of a bend at one loaded curvature."""

    loaded_curvature: float  # 1/mm
    moment: float  # N·mm
    neutral_axis: float  # mm from the inner face, under load
    finished_curvature: float  # 1/mm; 0 when it springs back straight

    @property
    def springs_back_straight(self) -> bool:
        return self.finished_curvature <= 0.0


def elastic_limit_curvature(section: Section, material: Material) -> float:
    """Curvature at first yield: the outermost fibre reaches εy."""
    c = section.centroid
    return material.yield_strain / max(c, section.depth - c)


def bend(section: Section, material: Material, kappa: float) -> Bend:
    """Load to curvature ``kappa`` (1/mm, > 0) and unload elastically."""
    centroid = section.centroid
    force, moment = force_and_moment(section, material, kappa, centroid)
    axis = centroid
    scale = material.yield_stress * section.area
    if abs(force) > 1e-12 * scale:  # unsymmetric section past yield: the axis moves
        axis = root(lambda a: force_and_moment(section, material, kappa, a)[0], 0.0, section.depth)
        force, moment = force_and_moment(section, material, kappa, axis)
    finished = kappa - moment / (material.modulus * section.inertia)
    if kappa <= elastic_limit_curvature(section, material) * (1 + 1e-12):
        finished = 0.0  # elastic: springs back straight (to rounding)
    return Bend(kappa, moment, axis, max(finished, 0.0))


def loaded_for_finished(section: Section, material: Material, finished: float) -> float:
    """The loaded curvature that springs back to ``finished`` (1/mm, > 0)."""
    k_e = elastic_limit_curvature(section, material)
    low = k_e
    high = max(2 * finished, finished + 4 * k_e)
    while bend(section, material, high).finished_curvature < finished:
        low, high = high, high * 2
    return root(lambda k: bend(section, material, k).finished_curvature - finished, low, high, xtol=1e-15, rtol=1e-13)
