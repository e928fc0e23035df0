"""What a curve is made of and what it gives: a Trial (one bend, measured) and a Prediction
(a feed or a radius, with the regime and the fit it came from).

Their own module, so that the fits (physics_fit.py), the curve (curve.py) and the stores
share them without importing one another.
"""

from __future__ import annotations

from dataclasses import dataclass, field

PRIOR, ONE_TRIAL, FIT = "prior", "one-trial", "fit"  # a prediction's regime (forming.md)


@dataclass(frozen=True, slots=True)
class Trial:
    d: float  # side-roll feed, mm
    R: float  # measured finished radius, mm
    at: str | None = None  # ISO 8601 time
    program: str | None = None
    note: str | None = None
    force: bool = False  # kept in the fit even when it looks wrong (curve record --force)
    F: float | None = None  # kN: the side-roll force read at rest at d on this piece (a measuring machine's run)

    def to_yaml(self) -> dict:
        row: dict = {"d": round(self.d, 6), "R": round(self.R, 6)}
        if self.F is not None:
            row["F"] = round(self.F, 4)
        for key in ("at", "program", "note"):
            value = getattr(self, key)
            if value is not None:
                row[key] = value
        if self.force:
            row["force"] = True
        return row


@dataclass(frozen=True, slots=True)
class Prediction:
    value: float  # feed (mm) or radius (mm)
    regime: str  # prior, one-trial, fit
    model: str
    trials: int
    detail: dict = field(default_factory=dict)

    def describe(self) -> str:
        if self.regime == PRIOR:
            return "physical prior (no trials)"
        if self.model == "physics" and "fitted" in self.detail:
            text = f"material and machine fitted to {self.trials} trial(s): {self.detail['fitted']}"
            if "correction_pct" in self.detail:
                text += f", local correction {self.detail['correction_pct']:+.3f} %"
            return text
        if self.regime == ONE_TRIAL:
            return "physical prior scaled through the one trial"
        if self.model == "powerlaw":
            return f"power law d = {self.detail['a']:.6g}·R^{self.detail['b']:.5g} (R² {self.detail['r2']:.5f}, n = {self.trials})"
        return f"prior corrected by {self.trials} trials (local fit, feed correction {self.detail['correction_pct']:+.3f} %)"
