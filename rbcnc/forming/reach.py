"""One rule for reach: every feed taken from a curve goes through :func:`feed_within_reach`.

The reachable finished radii of a section on a machine run from the smallest
(the side rolls' full travel, or the upper roll: the inner fibre can be no
tighter than the roll) to the largest the side rolls can still *hold*: above
it, a feed error of ± the rolls' position accuracy moves the radius by more
than the program's TOLERANCE.  A radius outside the range, or a feed past the
travel, is a :class:`FormingError` naming the range in shop numbers — never a
feed past travel, never an internal error.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING

from .materials import FormingError
from .solve import root

if TYPE_CHECKING:
    from .curve import Model, Prediction
    from .prior import Prior

INCH = 25.4


def shop(value: float, digits: int = 0) -> str:
    """A number as a shop writes it: no e-notation, thousands apart (``8 400``), never ``-0``."""
    text = f"{value:,.{digits}f}".replace(",", " ")
    if text.lstrip("-").strip("0. ") == "":
        text = text.lstrip("-")
    return text


def length(mm: float, inch: bool = False) -> str:
    """A length in the program's unit: ``1 012.4 mm`` or ``39.86 in``."""
    if inch:
        return f"{shop(mm / INCH, 2)} in"
    return f"{shop(mm, 1 if abs(mm) < 1000 else 0)} mm"


def radius_range(low: float, high: float, inch: bool = False) -> str:
    """``R211 … R8 400`` (mm) or ``R8.31 … R330.7 in``."""
    if inch:
        return f"R{shop(low / INCH, 2)} … R{shop(high / INCH, 2 if high / INCH < 100 else 1)} in"
    return f"R{shop(low)} … R{shop(high)}"


def signed_pct(value: float, digits: int = 3) -> str:
    """``+0.125 %``; a value that rounds to zero is ``0.000 %``, never ``-0.000 %``."""
    text = f"{value:+.{digits}f}"
    if float(text) == 0.0:
        text = f"{0.0:.{digits}f}"
    return f"{text} %"


@lru_cache(maxsize=256)
def reachable(prior: Prior, tolerance_pct: float = 1.0) -> tuple[float, float]:
    """(smallest, largest) finished radius the machine can make and hold to ``tolerance_pct`` (worked out once
    per prior and tolerance in a process: every radius from a feed asks for it, tens of root solves)."""
    accuracy = prior.rolls.accuracy
    top = prior.max_feed()
    smallest = prior.finished_radius(top)
    if smallest is None:
        raise FormingError("this section does not yield within the side-roll travel: it cannot be bent here")
    low_feed = prior.elastic_feed() + accuracy

    def spread(feed: float) -> float:
        """How far ± accuracy moves the radius, as a share of it, less the tolerance."""
        inner = prior.finished_radius(min(feed + accuracy, top))
        outer = prior.finished_radius(max(feed - accuracy, low_feed))
        middle = prior.finished_radius(feed)
        if inner is None or outer is None or middle is None:
            return math.inf
        return (outer - inner) / 2 / middle - tolerance_pct / 100

    if low_feed >= top or spread(top) > 0:
        raise FormingError(f"this section cannot be held to {tolerance_pct:g} % anywhere on the side-roll travel")
    start = low_feed + accuracy
    if spread(start) <= 0:
        largest = prior.finished_radius(start)
    else:
        largest = prior.finished_radius(root(spread, start, top, xtol=1e-9))
    if largest is None:
        raise FormingError("this section does not yield within the side-roll travel: it cannot be bent here")
    return smallest, largest


def out_of_reach(radius: float, low: float, high: float, tolerance_pct: float, accuracy: float,
                 inch: bool = False) -> FormingError:
    shown = f"R{shop(radius / INCH, 2)} in" if inch else f"R{shop(radius, 1 if radius < 100 else 0)}"
    if radius < low:
        why = "below it the side rolls run out of travel (or the inner fibre would be tighter than the upper roll)"
    else:
        why = (f"above it a feed error of ±{accuracy:g} mm (the side rolls' position accuracy) moves the radius by "
               f"more than the {tolerance_pct:g} % TOLERANCE")
    return FormingError(f"{shown} is out of reach: this machine bends this section to "
                        f"{radius_range(low, high, inch)}; {why}")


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
