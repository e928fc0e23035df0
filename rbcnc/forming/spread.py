"""The radius spread to expect from a feed: the prediction interval of ``curve predict`` and
``compile --explain`` ("R1000 ± 4 mm, fit, 3 trials").

Two parts, combined as independent: the model's own uncertainty (the physics
model's fitted parameters; else the trials' residuals over their number; else
an assumed error of the prior alone) and the material's piece-to-piece yield
scatter (the material library's ``scatter_pct``), each carried to the radius
through the prior's sensitivity d ln R / d ln d.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .curve import Model
from .materials import FormingError
from .prior import Prior

PRIOR_ERROR = 0.05  # the prior alone: a first part errs by a few percent (1.6–18 % on the plant; assumed 5 %, 1 σ)


def radius_spread(model: Model, radius: float, found) -> dict:
    """How far the radius a feed gives may lie from the target (1 σ, mm): the fit's own
    uncertainty and the material's piece-to-piece yield scatter, combined."""
    prior = model.prior
    feed = found.value
    scatter = prior.material.scatter_pct / 100
    try:
        nominal_r = prior.finished_radius(feed)
        softer = Prior(prior.rolls, prior.section, replace(prior.material,
                                                              yield_stress=prior.material.yield_stress * (1 + scatter)))
        scattered_r = softer.finished_radius(feed)
        material_mm = abs(scattered_r - nominal_r) if nominal_r and scattered_r else 0.0
        # d ln R / d ln d, from the prior
        upper, lower = prior.finished_radius(feed * 1.01), prior.finished_radius(feed * 0.99)
        slope = abs(math.log(upper / lower)) / (2 * 0.01) if upper and lower else 1.0
    except FormingError:
        material_mm, slope = 0.0, 1.0
    if model.physics is not None:
        fit_mm = radius * slope * model.physics.sd_ln_feed(radius)
        basis = "the fitted parameters' uncertainty"
    elif found.regime == "prior":
        fit_mm = radius * PRIOR_ERROR
        basis = f"the prior alone (assumed {100 * PRIOR_ERROR:g} %)"
    else:
        residuals = [r for r in model.residuals() if not math.isnan(r)]
        rms = math.sqrt(sum(r * r for r in residuals) / len(residuals)) if residuals else 100 * PRIOR_ERROR
        fit_mm = radius * rms / 100 / math.sqrt(max(len(residuals), 1))
        basis = "the trials' residuals"
    total = math.hypot(material_mm, fit_mm)
    return {"spread_mm": total, "spread": {"material_mm": material_mm, "fit_mm": fit_mm, "fit_basis": basis,
                                           "material_scatter_pct": 100 * scatter}}
