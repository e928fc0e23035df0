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


# ---------------------------------------------------------------------- tables, for programs of many radii
TABLE_POINTS = 160  # geometric from the elastic limit to 400 times it: 3.8 % apart
TABLE_SPAN = 400.0
_tables: dict[tuple, BendTable] = {}


@dataclass(frozen=True, slots=True)
class BendTable:
    """One section and material, tabulated once: loaded curvature, its moment, the finished curvature it
    springs back to, and the plastic work of bending to it per mm (forming/forces.py), on a geometric grid
    from 0 and the elastic limit up.  A radius's loaded curvature is interpolated in it and refined by one
    secant step through one exact bend (its error is the cube of the grid's: far under 1e-9 of the curvature,
    tests/test_tables.py); the work is the trapezoid over the grid (1e-4 of it)."""

    kappas: tuple[float, ...]
    moments: tuple[float, ...]
    finished: tuple[float, ...]
    work: tuple[float, ...]


def table_for(section: Section, material: Material) -> BendTable:
    """The table of ``section`` and ``material``, built at its first use and kept in this process (never a
    file).  A pure function of the two: whichever call builds it, every answer is the same, so a program
    compiles to the same canon in every process (a resume compares the canon's digest).  A fit, which tries
    a new material at every step, solves without one (:func:`solve_loaded`)."""
    key = (section, material)
    found = _tables.get(key)
    if found is not None:
        return found
    if len(_tables) >= 64:
        _tables.pop(next(iter(_tables)))
    k_e = elastic_limit_curvature(section, material)
    ratio = TABLE_SPAN ** (1 / (TABLE_POINTS - 1))
    kappas = [0.0] + [k_e * ratio**i for i in range(TABLE_POINTS)]
    moments, finished = [0.0], [0.0]
    for k in kappas[1:]:
        state = bend(section, material, k)
        moments.append(state.moment)
        finished.append(state.finished_curvature)
    ei = material.modulus * section.inertia
    work, total = [0.0], 0.0
    for i in range(1, len(kappas)):
        total += (moments[i] + moments[i - 1]) / 2 * (kappas[i] - kappas[i - 1])
        work.append(max(total - moments[i] * moments[i] / (2 * ei), 0.0))
    table = BendTable(tuple(kappas), tuple(moments), tuple(finished), tuple(work))
    _tables[key] = table
    return table


def interpolate(xs: tuple[float, ...], ys: tuple[float, ...], x: float) -> float:
    """Linear interpolation in a sorted table (clamped at its ends)."""
    from bisect import bisect_right

    i = bisect_right(xs, x)
    if i <= 0:
        return ys[0]
    if i >= len(xs):
        return ys[-1]
    x0, x1 = xs[i - 1], xs[i]
    return ys[i - 1] + (ys[i] - ys[i - 1]) * (x - x0) / (x1 - x0)


def _from_table(table: BendTable, section: Section, material: Material, finished: float) -> float | None:
    """The loaded curvature for ``finished`` from the table: interpolated, then one secant step through an
    exact bend and the nearer grid point; None outside the table (the root solve then)."""
    from bisect import bisect_right

    values = table.finished  # rises with the loaded curvature: 0 up to the elastic limit
    i = bisect_right(values, finished)
    if i <= 1 or i >= len(values) or not values[i - 1] < finished <= values[i]:
        return None
    k0, k1 = table.kappas[i - 1], table.kappas[i]
    f0, f1 = values[i - 1], values[i]
    guess = k0 + (k1 - k0) * (finished - f0) / (f1 - f0)
    # secant steps from the interpolation, each through one exact bend, inside the grid interval: near the
    # elastic limit the finished curvature bends sharply, elsewhere the first step is exact to 1e-10
    previous, f_previous = (k0, f0) if abs(guess - k0) < abs(guess - k1) else (k1, f1)
    for _ in range(4):
        at = bend(section, material, guess).finished_curvature
        if abs(at - finished) <= 1e-11 * finished:
            return guess
        if at == f_previous:
            return None
        step = guess + (finished - at) * (guess - previous) / (at - f_previous)
        if not k0 <= step <= k1:
            return None
        previous, f_previous, guess = guess, at, step
    return None  # not converged (at the elastic limit's kink): the root solve, which always is


def loaded_for_finished(section: Section, material: Material, finished: float) -> float:
    """The loaded curvature that springs back to ``finished`` (1/mm, > 0), through the table of this section
    and material: for a material used for many radii (a program's, a fitted curve's)."""
    found = _from_table(table_for(section, material), section, material, finished)
    return solve_loaded(section, material, finished) if found is None else found


def solve_loaded(section: Section, material: Material, finished: float) -> float:
    """:func:`loaded_for_finished` by a root solve alone, no table: for materials tried once (a fit's)."""
    k_e = elastic_limit_curvature(section, material)
    low = k_e
    high = max(2 * finished, finished + 4 * k_e)
    while bend(section, material, high).finished_curvature < finished:
        low, high = high, high * 2
    return root(lambda k: bend(section, material, k).finished_curvature - finished, low, high, xtol=1e-15, rtol=1e-13)
