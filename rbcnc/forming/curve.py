"""The R–d curve: trials of one machine, material and section, and the models
that turn a target radius into a side-roll feed (and a feed into a radius).

Three models:

- ``physics`` (the default) — the batch's yield and hardening and the
  machine's pinch, concentration and feed scale fitted to the trials
  (physics_fit.py), with the ``local`` correction of its own residuals on top.
- ``powerlaw`` — the paper's: d = a·R^b, least squares in log space.
- ``local`` — the prior's shape corrected by the trials.  Each trial gives
  the log-ratio r = ln(d_trial / d_prior(R_trial)) of what the machine needed
  to what the physics predicted; r is a smooth function of ln R, fitted by
  local (kernel-weighted) linear regression around the target, with a small
  ridge on the slope so that clustered trials do not extrapolate wildly.  The
  prior carries the shape (geometry, springback), the trials carry what the
  prior gets wrong (the material as delivered, the machine's compliance, the
  loaded shape).

With fewer trials than a model needs, both fall back in the order forming.md
states: one trial — the prior scaled to pass through it; none — the prior.
Every prediction says its regime.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rbcnc.text.numbers import shop

from .bends import FIT, ONE_TRIAL, PRIOR, Prediction, Trial
from .geometry import check_feed
from .materials import FormingError
from .prior import Prior
from .reach import out_of_reach, reachable
from .solve import root

MODELS = ("physics", "local", "powerlaw")
DEFAULT_MODEL = "physics"
# ``default`` is what curve files of rbcnc before the physics model say: the default model
ALIASES = {"default": DEFAULT_MODEL}

BANDWIDTH = 0.7  # kernel width, in ln R (a factor of 2 in radius), far from any trial
MIN_BANDWIDTH = 0.15  # … and where a trial sits at the target
SLOPE_RIDGE = 0.01  # penalty on the correction's slope (per unit ln R)


@dataclass(frozen=True, slots=True)
class PowerFit:
    a: float
    b: float
    r2: float
    n: int
    residuals: tuple[float, ...]  # ln d − ln d_fit per trial

    def feed(self, radius: float) -> float:
        try:
            return self.a * radius**self.b
        except OverflowError:
            raise FormingError(f"the power law d = {self.a:.4g}·R^{self.b:.4g} cannot give a feed for R{radius:g}: "
                               "its trials disagree too much") from None

    def radius(self, feed: float) -> float:
        return (feed / self.a) ** (1 / self.b)

    def to_yaml(self) -> dict:
        return {"a": float(f"{self.a:.8g}"), "b": float(f"{self.b:.8g}"), "r2": float(f"{self.r2:.8g}"), "n": self.n}


MIN_SPREAD = math.log(1.05)  # the radii a power law needs: at least 5 % apart


def fit_powerlaw(trials: list[Trial]) -> PowerFit | None:
    """d = a·R^b by least squares in log space; None below two radii at least 5 % apart (closer ones
    cannot tell an exponent: two bends at R1823 and R1824 would give one of thousands)."""
    if len(trials) < 2:
        return None
    radii = [t.R for t in trials]
    if math.log(max(radii) / min(radii)) < MIN_SPREAD:
        return None
    import numpy as np

    u = np.log(radii)
    v = np.log([t.d for t in trials])
    design = np.column_stack([np.ones_like(u), u])
    (ln_a, b), *_ = np.linalg.lstsq(design, v, rcond=None)
    fitted = ln_a + b * u
    residuals = v - fitted
    total = float(np.sum((v - v.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residuals**2)) / total if total > 0 else 1.0
    return PowerFit(math.exp(ln_a), float(b), r2, len(trials), tuple(float(r) for r in residuals))


@dataclass(slots=True)
class Curve:
    """One machine, material and section: its trials and how it predicts."""

    machine: str
    material: str
    section: dict  # {"kind": "Z", "H": 40, …}
    model: str = DEFAULT_MODEL
    trials: list[Trial] = field(default_factory=list)
    prior_data: dict | None = None  # the material data the prior was built with

    def __post_init__(self) -> None:
        if self.model in ALIASES:
            self.model = ALIASES[self.model]

    def key(self) -> tuple:
        return identity(self.machine, self.material, self.section)


def material_data(material) -> dict:
    """The material data a curve file keeps (``prior:``) so that it alone reproduces its prior."""
    return {"modulus_mpa": material.modulus, "yield_mpa": material.yield_stress, "hardening_mpa": material.hardening}


def prior_material(curve: Curve, fallback):
    """The material the curve's prior is built with: the curve's own data when it
    has them (its trials are corrections to that prior), else ``fallback``."""
    from .materials import material

    data = curve.prior_data
    if not data:
        return fallback
    return material(
        curve.material,
        data.get("yield_mpa"),
        data["modulus_mpa"] / 1000 if "modulus_mpa" in data else None,
        data.get("hardening_mpa"),
    )


def identity(machine: str, material: str, section: dict) -> tuple:
    dims = tuple(sorted((str(k).upper(), float(v)) for k, v in section.items() if str(k).lower() != "kind"))
    return (machine.lower(), material.upper(), str(section.get("kind", "")).upper(), dims)


OUTLIER_FLOOR = 0.25  # a trial's feed more than e^0.25 (28 %) off what the others say is suspect …
OUTLIER_MADS = 4.0  # … and more than this many robust deviations off
FAR_OFF = math.log(2.0)  # with one or two trials: a feed twice or half what the physics says


def find_outliers(trials: list[Trial], prior: Prior) -> dict[int, str]:
    """index -> why, for the trials that look wrong against the rest (and the prior)."""
    found: dict[int, str] = {}
    placed: list[tuple[int, float]] = []
    for index, trial in enumerate(trials):
        try:
            placed.append((index, math.log(trial.d / prior.feed_for(trial.R))))
        except (FormingError, ValueError):
            if not trial.force:
                found[index] = (f"R{trial.R:g} is not a radius this section bends at any feed on this machine "
                                "(a typo, or feed and radius swapped?)")
    if len(placed) >= 3:
        import statistics

        middle = statistics.median(c for _, c in placed)
        mad = statistics.median_high(abs(c - middle) for _, c in placed)
        limit = max(OUTLIER_MADS * 1.4826 * mad, OUTLIER_FLOOR)
        for index, c in placed:
            if abs(c - middle) > limit and not trials[index].force:
                found[index] = (f"its feed is {100 * math.expm1(c - middle):+.0f} % off what the other trials say "
                                "for its radius")
    else:
        for index, c in placed:
            if abs(c) > FAR_OFF and not trials[index].force:
                found[index] = f"its feed is {100 * math.expm1(c):+.0f} % off what the physics says for its radius"
    return found


class ContentKey:
    """A tuple as a dictionary key whose hash is worked out once (a curve's trials are hashed at every radius)."""

    __slots__ = ("value", "_hash")

    def __init__(self, value: tuple) -> None:
        self.value = value
        self._hash = hash(value)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ContentKey) and self._hash == other._hash and self.value == other.value


FEEDS: dict[tuple, Prediction] = {}  # (what, model content, radius or feed) -> its answer, in this process
FEEDS_KEPT = 50_000


def _remembered(key: tuple, work) -> Prediction:
    found = FEEDS.get(key)
    if found is None:
        found = work()
        if len(FEEDS) >= FEEDS_KEPT:
            FEEDS.clear()
        FEEDS[key] = found
    return found


class Model:
    """Predictions from a curve's trials and its physical prior."""

    def __init__(self, curve: Curve, prior: Prior) -> None:
        if curve.model not in MODELS:
            raise FormingError(f"unknown curve model {curve.model!r}; the models are {', '.join(MODELS)}")
        self.curve = curve
        self.prior = prior
        # a trial far off the rest (a typo, a radius 10x off, feed and radius swapped) is kept in the
        # file, flagged and left out of the fit, unless it was recorded with --force
        self.outliers = find_outliers(curve.trials, prior)
        self.trials = [t for i, t in enumerate(curve.trials) if i not in self.outliers]
        self.power = fit_powerlaw(self.trials) if curve.model == "powerlaw" else None
        self.physics = None
        if curve.model == "physics" and self.trials:
            from .physics_fit import fit

            self.physics = fit(self.trials, prior)
            if self.physics is not None and not _falls(self.physics, prior):
                # trials that pull the physics out of shape (a tighter radius bent at less feed than a wider one
                # near it): a curve whose feed rises with the radius bends nothing right; the prior, corrected
                # locally by the trials, keeps its shape
                self.physics = None
        self._corrections: list[tuple[float, float]] | None = None
        # what the model's answers depend on, whole: two compiles of one curve share their feeds (FEEDS)
        self.key = ContentKey((prior, curve.model, tuple((t.d, t.R, t.F, t.force) for t in curve.trials)))

    @property
    def params(self) -> tuple[float, ...]:
        """The physics fit's parameters (physics_fit.PARAMS), or the prior's (all 0) without a fit."""
        return self.physics.params if self.physics is not None else (0.0,) * 5

    @property
    def regime(self) -> str:
        n = len(self.trials)
        if n == 0:
            return PRIOR
        if n == 1 or (self.curve.model == "powerlaw" and self.power is None):
            return ONE_TRIAL
        return FIT

    # ------------------------------------------------------------ corrections
    def corrections(self) -> list[tuple[float, float]]:
        """(ln R, ln(d / d_prior(R))) of every trial."""
        if self._corrections is None:
            found = []
            base = self.physics.feed_for if self.physics is not None else self.prior.feed_for
            for trial in self.trials:
                try:
                    found.append((math.log(trial.R), math.log(trial.d / base(trial.R))))
                except (FormingError, ValueError):
                    continue  # a trial the prior cannot place (beyond its range) teaches nothing here
            self._corrections = found
        return self._corrections

    def correction(self, radius: float) -> float:
        """ln(d / d_prior) at ``radius`` for the local model (or of the physics fit, whose residuals it then corrects)."""
        points = self.corrections()
        if not points:
            return 0.0
        if len(points) == 1:
            return points[0][1]
        u0 = math.log(radius)
        # the kernel narrows where trials sit near the target (a shop repeats its radii):
        # twice the distance to the nearest trial, between MIN_BANDWIDTH and BANDWIDTH
        nearest = min(abs(u - u0) for u, _ in points)
        width = min(BANDWIDTH, max(MIN_BANDWIDTH, 2 * nearest))
        # weighted least squares for c0 + c1·(u − u0) with a ridge on c1
        s_w = s_wu = s_wuu = s_wr = s_wur = 0.0
        for u, r in points:
            x = u - u0
            w = math.exp(-0.5 * (x / width) ** 2) + 1e-6
            s_w += w
            s_wu += w * x
            s_wuu += w * x * x
            s_wr += w * r
            s_wur += w * x * r
        ridge = SLOPE_RIDGE * s_w
        det = s_w * (s_wuu + ridge) - s_wu * s_wu
        if det <= 0:
            return s_wr / s_w
        found = ((s_wuu + ridge) * s_wr - s_wu * s_wur) / det
        # never more than any trial says: a trend between two trials that disagree, carried far beyond them,
        # would make the feed rise with the radius
        residuals = [r for _, r in points]
        return min(max(found, min(residuals)), max(residuals))

    # ------------------------------------------------------------ predictions
    def _detail(self) -> dict:
        if self.power is not None:
            return {"a": self.power.a, "b": self.power.b, "r2": self.power.r2}
        return {}

    def _value(self, radius: float) -> tuple[float, float | None, float | None]:
        """(feed, the feed before the correction, the correction ln(d / that)) for ``radius``.  With one
        trial the correction is a constant: the prior (or the fitted prior) scaled through the trial."""
        if self.regime == FIT and self.power is not None:
            return self.power.feed(radius), None, None
        base = self.physics.feed_for(radius) if self.physics is not None else self.prior.feed_for(radius)
        if self.regime == PRIOR:
            return base, base, None
        r = self.correction(radius)
        return base * math.exp(r), base, r

    def feed_for(self, radius: float) -> Prediction:
        """The feed for ``radius`` (remembered in this process by the model's content: a language server or a
        console compiles one program again and again; never kept in a file)."""
        return _remembered(("feed", self.key, radius), lambda: self._feed_for(radius))

    def _feed_for(self, radius: float) -> Prediction:
        if not radius > 0 or not math.isfinite(radius):
            raise FormingError(f"a radius must be positive, not {radius:g} mm")
        regime = self.regime
        value, base, r = self._value(radius)
        if base is None:
            detail = self._detail()
        else:
            detail = {"prior_feed": base}
            if self.physics is not None:
                detail = {"prior_feed": self.prior.feed_for(radius), **self.physics.describe(),
                          "fitted": self.physics.text(), "sd_ln_feed": self.physics.sd_ln_feed(radius)}
            if r is not None:
                if regime == ONE_TRIAL:
                    detail["scale"] = math.exp(r)
                else:
                    detail["correction_pct"] = 100 * math.expm1(r)
        return Prediction(value, regime, self.curve.model, len(self.trials), detail)

    def radius_for(self, feed: float) -> Prediction:
        """The finished radius a feed gives (None-free: raises when it springs back straight); remembered as
        :meth:`feed_for` is (a measured pass asks it at every G72 of two passes or more)."""
        return _remembered(("radius", self.key, feed), lambda: self._radius_for(feed))

    def _radius_for(self, feed: float) -> Prediction:
        check_feed(feed, self.prior.rolls)
        regime = self.regime
        model = self.curve.model
        n = len(self.trials)
        if regime == FIT and self.power is not None:
            return Prediction(self.power.radius(feed), regime, model, n, self._detail())
        smallest, largest = reachable(self.prior)
        lo, hi = math.log(smallest * 0.5), math.log(min(largest, smallest * 1e4))

        def gap(u: float) -> float:
            return math.log(self._value(math.exp(u))[0]) - math.log(feed)

        if gap(hi) > 0:
            raise FormingError(f"feed {feed:g} mm is too small: the part springs back (nearly) straight")
        if gap(lo) < 0:
            raise FormingError(f"feed {feed:g} mm is beyond what the curve can place")
        u = root(gap, lo, hi, xtol=1e-12)
        at = self.feed_for(math.exp(u))
        return Prediction(math.exp(u), regime, model, n, at.detail)

    def residuals(self) -> list[float]:
        """Per trial of the file (outliers too), (R_model(d) − R) / R in percent, with the current fit."""
        out = []
        for trial in self.curve.trials:
            try:
                out.append(100 * (self.radius_for(trial.d).value - trial.R) / trial.R)
            except FormingError:
                out.append(math.nan)
        return out


def feed_within_reach(model: Model, radius: float, tolerance_pct: float = 1.0, inch: bool = False,
                      reach: tuple[float, float] | None = None) -> Prediction:
    """The feed for ``radius`` from ``model`` — only for a radius within reach, and a feed within travel."""
    if not radius > 0 or not math.isfinite(radius):
        raise FormingError(f"a radius must be positive, not {radius:g} mm")
    low, high = reach if reach is not None else reachable(model.prior, tolerance_pct)
    if not low <= radius <= high:
        raise out_of_reach(radius, low, high, tolerance_pct, model.prior.rolls.accuracy, inch)
    prediction = model.feed_for(radius)
    travel = model.prior.rolls.travel
    if not 0 < prediction.value <= travel:
        raise FormingError(f"R{shop(radius)} needs a side-roll feed of {prediction.value:.3f} mm, outside the "
                           f"travel 0 … {travel:g} mm: the curve's trials say this machine cannot bend it")
    return prediction


def _falls(physics: Any, prior: Prior) -> bool:
    """The fitted physics asks less feed for every larger radius over the machine's reach (sampled)."""
    try:
        smallest, largest = reachable(prior)
    except FormingError:
        return True
    top = min(largest, smallest * 1e3)
    radii = [smallest * (top / smallest) ** (index / 15) for index in range(16)]
    feeds = []
    for radius in radii:
        try:
            feeds.append(physics.feed_for(radius))
        except (FormingError, ValueError):
            continue
    return all(later < earlier for earlier, later in zip(feeds, feeds[1:]))
