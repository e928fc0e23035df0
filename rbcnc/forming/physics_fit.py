"""The ``physics`` curve model: identify the material and the machine from the trials.

A forming engineer reads a first bend as the batch's effective yield, two as
yield and hardening, more as the machine's effective pinch and compliance.
This model fits three parameters of the prior's own forming model to the
trials by regularised least squares (Gauss-Newton on ln d), each pulled toward
the library's value by a Gaussian prior of documented width:

- ``yield``: the effective yield stress, a factor on the material's (width 10 %);
- ``hardening``: the hardening modulus, a factor (width 30 %);
- ``feed scale``: the machine's effective pinch and compliance, a factor on the
  feed every radius needs (width 3 %).

One trial moves mostly the yield (the widest prior that the data see); the
covariance of the fit, (JᵀJ/σ² + Λ⁻¹)⁻¹ with σ the trials' scatter in ln d,
gives each parameter's uncertainty and every feed's spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from .materials import FormingError

if TYPE_CHECKING:
    from .curve import Trial
    from .prior import Prior

WIDTHS = (0.10, 0.30, 0.03)  # prior standard deviations of ln(yield factor), ln(hardening factor), ln(feed scale)
NOISE = 0.005  # the trials' scatter in ln d (about 1 % yield scatter)
NAMES = ("yield", "hardening", "feed scale")


@dataclass(frozen=True, slots=True)
class PhysicsFit:
    params: tuple[float, float, float]  # ln factors
    covariance: tuple[tuple[float, ...], ...]
    prior: Prior  # the prior with the fitted material
    scale: float  # the fitted feed scale

    def feed_for(self, radius: float) -> float:
        return self.prior.feed_for(radius) * self.scale

    def sd_ln_feed(self, radius: float, nominal: Prior) -> float:
        """The fit's standard deviation of ln d at ``radius`` (from the parameters' covariance)."""
        g = _gradient(nominal, radius, self.params)
        cov = self.covariance
        return math.sqrt(max(sum(g[i] * cov[i][j] * g[j] for i in range(3) for j in range(3)), 0.0))

    def describe(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for index, name in enumerate(NAMES):
            out[f"{name}_factor"] = math.exp(self.params[index])
            out[f"{name}_sd_pct"] = 100 * math.sqrt(self.covariance[index][index])
        return out


def _prior_with(nominal: Prior, params: tuple[float, float, float]) -> Prior:
    from .prior import Prior

    material = replace(nominal.material, yield_stress=nominal.material.yield_stress * math.exp(params[0]),
                       hardening=nominal.material.hardening * math.exp(params[1]))
    return Prior(nominal.rolls, nominal.section, material)


def _ln_feed(nominal: Prior, radius: float, params: tuple[float, float, float]) -> float:
    return math.log(_prior_with(nominal, params).feed_for(radius)) + params[2]


def _gradient(nominal: Prior, radius: float, params: tuple[float, float, float], step: float = 1e-4) -> list[float]:
    base = _ln_feed(nominal, radius, params)
    out = []
    for index in range(2):
        moved = list(params)
        moved[index] += step
        out.append((_ln_feed(nominal, radius, (moved[0], moved[1], moved[2])) - base) / step)
    out.append(1.0)  # the feed scale enters ln d directly
    return out


def _solve3(a: list[list[float]], b: list[float]) -> list[float]:
    """a x = b for a symmetric positive definite 3 × 3 (Gauss elimination, a is the regularised normal matrix)."""
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for col in range(3):
        pivot = max(range(col, 3), key=lambda r: abs(m[r][col]))
        m[col], m[pivot] = m[pivot], m[col]
        for row in range(col + 1, 3):
            factor = m[row][col] / m[col][col]
            for k in range(col, 4):
                m[row][k] -= factor * m[col][k]
    x = [0.0, 0.0, 0.0]
    for row in (2, 1, 0):
        x[row] = (m[row][3] - sum(m[row][k] * x[k] for k in range(row + 1, 3))) / m[row][row]
    return x


def _inverse3(a: list[list[float]]) -> tuple[tuple[float, ...], ...]:
    columns = [_solve3(a, [1.0 if i == j else 0.0 for i in range(3)]) for j in range(3)]
    return tuple(tuple(columns[j][i] for j in range(3)) for i in range(3))


def fit(trials: list[Trial], nominal: Prior, iterations: int = 8) -> PhysicsFit:
    """The regularised least-squares fit of the three parameters to ``trials``."""
    params = [0.0, 0.0, 0.0]
    points = []
    for trial in trials:
        try:
            nominal.feed_for(trial.R)
        except (FormingError, ValueError):
            continue
        points.append((trial.R, math.log(trial.d)))
    lam = [1 / w**2 for w in WIDTHS]
    normal = [[lam[i] if i == j else 0.0 for j in range(3)] for i in range(3)]
    for _ in range(iterations):
        jtj = [[0.0] * 3 for _ in range(3)]
        jtr = [0.0, 0.0, 0.0]
        current = (params[0], params[1], params[2])
        for radius, ln_d in points:
            try:
                g = _gradient(nominal, radius, current)
                residual = ln_d - _ln_feed(nominal, radius, current)
            except (FormingError, ValueError):
                continue
            for i in range(3):
                jtr[i] += g[i] * residual / NOISE**2
                for j in range(3):
                    jtj[i][j] += g[i] * g[j] / NOISE**2
        normal = [[jtj[i][j] + (lam[i] if i == j else 0.0) for j in range(3)] for i in range(3)]
        rhs = [jtr[i] - lam[i] * params[i] for i in range(3)]
        step = _solve3(normal, rhs)
        params = [p + s for p, s in zip(params, step)]
        params[0] = min(max(params[0], -0.7), 0.7)  # a factor of 2 either way at most: a typo is an outlier
        params[1] = min(max(params[1], -1.5), 1.5)
        if max(abs(s) for s in step) < 1e-7:
            break
    final = (params[0], params[1], params[2])
    return PhysicsFit(final, _inverse3(normal), _prior_with(nominal, final), math.exp(final[2]))
