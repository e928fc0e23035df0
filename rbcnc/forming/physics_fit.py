"""The ``physics`` curve model (the default): identify the material and the machine from the trials.

A forming engineer reads a first bend as the batch's effective yield, two as
yield and hardening, more as the machine's effective pinch and compliance.
This model fits five parameters of a generalised prior to the trials by
regularised least squares (Gauss-Newton on ln d), each pulled toward its
nominal value by a Gaussian prior of documented width (``PARAMS``).

The generalised prior: the bilinear section springs back as in the prior,
κ_f = κ0 − M(κ0)/EI, but the side rolls need not press the profile onto the
circle of the pinch curvature κ0.  The loaded profile is not a circle: its
curvature peaks at the pinch and falls along the span (the exit side unloads
elastically from the pinch; the frame gives under the bending force), so the
circle through the rolls is flatter than κ0 by a share of the moment's elastic
curvature and a share of the permanent one:

    κ_geo = κ0 − pinch·M0/EI − concentration·κ_f,   d = feed(κ_geo)·scale

The prior is pinch = concentration = 0, scale = 1.  The two shape terms differ
in how they grow with the radius (the elastic share weighs most near the
elastic limit, at large radii; the plastic share at small ones), which is what
lets two or three trials at different radii tell them apart; the yield moves
the elastic limit itself.  One trial moves the parameters in proportion to
their prior widths times their effect at its radius; the covariance of the fit,
(JᵀWJ + Λ⁻¹)⁻¹, gives each parameter's uncertainty and every feed's spread.
The trials' scatter W⁻¹ is the material's piece-to-piece yield scatter carried
to ln d (plus 0.1 % for the measurement).

The widths were chosen on bench/curve_convergence.py's plants (two
independent plant models and their variants); docs/forming.md gives the
figures and the reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

from .geometry import feed_for_loaded_radius
from .materials import FormingError
from .springback import bend, loaded_for_finished, solve_loaded

if TYPE_CHECKING:
    from .bends import Trial
    from .prior import Prior


@dataclass(frozen=True, slots=True)
class Param:
    name: str
    width: float  # prior standard deviation
    low: float  # bounds of a plausible fit: a value past them is a wrong trial, not a material
    high: float
    log: bool  # a factor (fitted as its logarithm) or a plain number


PARAMS = (
    Param("yield", 0.10, -0.7, 0.7, True),  # the batch's yield: mill certificates scatter ±10 %
    Param("hardening", 0.30, -1.5, 1.5, True),  # the hardening modulus: a tangent, known to ±30 %
    Param("pinch", 0.20, -1.0, 1.0, False),  # share of M0/EI off the loaded circle (1/3: a clamped cantilever)
    Param("concentration", 0.05, -0.5, 0.5, False),  # share of the permanent curvature off the loaded circle
    Param("feed scale", 0.03, -0.5, 0.5, True),  # the side rolls' geometry (x0 ± a few mm)
)
COUNT = len(PARAMS)
MEASUREMENT = 0.001  # a measured radius's own error, in ln d
STEP = 1e-4  # for the numerical derivatives by the yield and the hardening


@dataclass(frozen=True, slots=True)
class PhysicsFit:
    params: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]
    nominal: Prior

    def feed_for(self, radius: float) -> float:
        return math.exp(ln_feed(self.nominal, radius, self.params, exact=False))  # one material, many radii

    def sd_ln_feed(self, radius: float) -> float:
        """The fit's standard deviation of ln d at ``radius`` (from the parameters' covariance)."""
        _, g = _value_and_gradient(self.nominal, radius, self.params)
        cov = self.covariance
        return math.sqrt(max(sum(g[i] * cov[i][j] * g[j] for i in range(COUNT) for j in range(COUNT)), 0.0))

    def parameters(self) -> list[dict]:
        """Each parameter with its value, standard deviation and prior width (``curve show``)."""
        out = []
        for index, param in enumerate(PARAMS):
            sd = math.sqrt(max(self.covariance[index][index], 0.0))
            value = math.exp(self.params[index]) if param.log else self.params[index]
            out.append({"name": param.name, "kind": "factor" if param.log else "share", "value": value,
                        "sd": 100 * sd if param.log else sd, "sd_unit": "%" if param.log else "",
                        "prior_width": 100 * param.width if param.log else param.width,
                        "at_bound": not param.low < self.params[index] < param.high})
        return out

    def text(self) -> str:
        """One line for people: ``yield ×1.031 (±4.2 %), …, pinch +0.240 (±0.060), …``."""
        parts = []
        for row in self.parameters():
            if row["kind"] == "factor":
                parts.append(f"{row['name']} ×{row['value']:.3f} (±{row['sd']:.1f} %)")
            else:
                parts.append(f"{row['name']} {row['value']:+.3f} (±{row['sd']:.3f})")
            if row["at_bound"]:
                parts[-1] += " AT ITS BOUND (the trials ask for more than a plausible machine: check them)"
        return ", ".join(parts)

    def describe(self) -> dict[str, float]:
        """:meth:`parameters` as flat keys: ``yield_factor``, ``yield_sd_pct``, …, ``pinch``, ``pinch_sd``."""
        out: dict[str, float] = {}
        for row in self.parameters():
            key = row["name"].replace(" ", "_")
            if row["kind"] == "factor":
                out[f"{key}_factor"], out[f"{key}_sd_pct"] = row["value"], row["sd"]
            else:
                out[key], out[f"{key}_sd"] = row["value"], row["sd"]
        return out


def fitted_material(nominal: Prior, params):
    """The material the parameters describe: the nominal one with their yield and hardening factors."""
    m = nominal.material
    return replace(m, yield_stress=m.yield_stress * math.exp(params[0]), hardening=m.hardening * math.exp(params[1]))


def _state(nominal: Prior, radius: float, params, exact: bool = True) -> tuple[float, float, float]:
    """(κ0, M0/EI, κ_f) of the fitted material at finished radius ``radius`` (``exact``: a root solve, for a
    material tried once; else through the material's table, for one used for many radii)."""
    material = fitted_material(nominal, params)
    section = nominal.section
    kappa0 = (solve_loaded if exact else loaded_for_finished)(section, material, 1 / radius)
    elastic = bend(section, material, kappa0).moment / (material.modulus * section.inertia)
    return kappa0, elastic, 1 / radius


def _ln_geometric(nominal: Prior, kappa: float) -> float:
    if not kappa > 0:
        raise FormingError("the fitted loaded shape needs no feed at all: not a plausible machine")
    return math.log(feed_for_loaded_radius(1 / kappa, nominal.depth, nominal.rolls))


def _shape(kappa0: float, elastic: float, finished: float, params) -> float:
    return kappa0 - params[2] * elastic - params[3] * finished


def ln_feed(nominal: Prior, radius: float, params, exact: bool = True) -> float:
    """ln d for the finished radius ``radius`` with the parameters ``params`` (``exact``: see ``_state``)."""
    kappa0, elastic, finished = _state(nominal, radius, params, exact)
    return _ln_geometric(nominal, _shape(kappa0, elastic, finished, params)) + params[4]


def _value_and_gradient(nominal: Prior, radius: float, params) -> tuple[float, list[float]]:
    """ln d and its derivatives by the parameters.  The material ones without re-solving the
    springback: at a fixed finished curvature κ0 − m = κ_f (m = M(κ0)/EI), a parameter θ moves
    m by dm/dθ = (∂M/∂θ)/EI / (1 − M'(κ0)/EI), and κ_geo by (1 − pinch)·dm/dθ; the shape ones
    through the geometry's slope; the scale exactly."""
    material = fitted_material(nominal, params)
    section = nominal.section
    ei = material.modulus * section.inertia
    finished = 1 / radius
    kappa0 = solve_loaded(section, material, finished)
    moment = bend(section, material, kappa0).moment
    elastic = moment / ei
    kappa = _shape(kappa0, elastic, finished, params)
    base = _ln_geometric(nominal, kappa)
    slope = (_ln_geometric(nominal, kappa * (1 + STEP)) - base) / (kappa * STEP)  # ∂ln d/∂κ_geo
    tangent = (bend(section, material, kappa0 * (1 + STEP)).moment - moment) / (kappa0 * STEP) / ei
    grad = []
    for index in (0, 1):
        moved = list(params)
        moved[index] += STEP
        if tangent < 0.999:
            dm = (bend(section, fitted_material(nominal, moved), kappa0).moment - moment) / ei / STEP / (1 - tangent)
            grad.append(slope * (1 - params[2]) * dm)
        else:  # at the elastic limit the closed form is singular: re-solve the springback
            k0, el, fin = _state(nominal, radius, moved)
            grad.append((_ln_geometric(nominal, _shape(k0, el, fin, moved)) - base) / STEP)
    grad.extend((-slope * elastic, -slope * finished, 1.0))
    return base + params[4], grad


def _solve(a: list[list[float]], b: list[float]) -> list[float]:
    """a x = b for the small symmetric positive definite normal matrix (Gauss elimination with pivoting)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(m[r][col]))
        m[col], m[pivot] = m[pivot], m[col]
        for row in range(col + 1, n):
            factor = m[row][col] / m[col][col]
            for k in range(col, n + 1):
                m[row][k] -= factor * m[col][k]
    x = [0.0] * n
    for row in range(n - 1, -1, -1):
        x[row] = (m[row][n] - sum(m[row][k] * x[k] for k in range(row + 1, n))) / m[row][row]
    return x


def _inverse(a: list[list[float]]) -> tuple[tuple[float, ...], ...]:
    n = len(a)
    columns = [_solve(a, [1.0 if i == j else 0.0 for i in range(n)]) for j in range(n)]
    return tuple(tuple(columns[j][i] for j in range(n)) for i in range(n))


def _clamp(params: list[float]) -> list[float]:
    return [min(max(p, param.low), param.high) for p, param in zip(params, PARAMS)]


def fit(trials: list[Trial], nominal: Prior, iterations: int = 20) -> PhysicsFit:
    """The regularised least-squares fit of the parameters to ``trials`` (Levenberg-Marquardt on the
    Gauss-Newton normal equations, bounded to plausible values).  The same trials on the same prior
    are fitted once per process (a language server or the console compiles a program many times)."""
    return _fit(tuple((t.d, t.R) for t in trials), nominal, iterations)


@lru_cache(maxsize=128)
def _fit(bends: tuple[tuple[float, float], ...], nominal: Prior, iterations: int) -> PhysicsFit:
    scatter = nominal.material.scatter_pct / 100
    zero = [0.0] * COUNT
    points = []  # (radius, ln d, weight)
    for feed, radius in bends:
        try:
            _, g = _value_and_gradient(nominal, radius, zero)
        except (FormingError, ValueError):
            continue  # a radius the prior cannot place teaches nothing here
        sigma = math.hypot(scatter * g[0], MEASUREMENT)
        points.append((radius, math.log(feed), 1 / sigma**2))
    lam = [1 / p.width**2 for p in PARAMS]

    def normal_equations(params: list[float]) -> tuple[list[list[float]], list[float], float]:
        jtj = [[lam[i] if i == j else 0.0 for j in range(COUNT)] for i in range(COUNT)]
        rhs = [-lam[i] * params[i] for i in range(COUNT)]
        cost = sum(lam[i] * params[i] ** 2 for i in range(COUNT))
        for radius, ln_d, weight in points:
            value, g = _value_and_gradient(nominal, radius, params)
            residual = ln_d - value
            cost += weight * residual * residual
            for i in range(COUNT):
                rhs[i] += weight * g[i] * residual
                for j in range(COUNT):
                    jtj[i][j] += weight * g[i] * g[j]
        return jtj, rhs, cost

    params = zero
    jtj, rhs, cost = normal_equations(params)
    damping = 1e-3  # Levenberg-Marquardt: a step that raises the cost is retried shorter and steeper
    for _ in range(iterations):
        improved = False
        for _ in range(8):
            damped = [[jtj[i][j] * (1 + damping if i == j else 1) for j in range(COUNT)] for i in range(COUNT)]
            step = _solve(damped, rhs)
            trial_params = _clamp([p + s for p, s in zip(params, step)])
            try:
                new = normal_equations(trial_params)
            except (FormingError, ValueError):  # past the model's domain (no feed left): shorter
                damping *= 4
                continue
            if new[2] < cost:
                improved = True
                break
            damping *= 4
        if not improved:
            break
        moved = max(abs(a - b) for a, b in zip(trial_params, params))
        params = trial_params
        jtj, rhs, cost = new
        damping = max(damping / 3, 1e-7)
        if moved < 1e-5:  # a feed then moves by ~1e-5 of itself: far inside the rolls' ±0.01 mm
            break
    return PhysicsFit(tuple(params), _inverse(jtj), nominal)
