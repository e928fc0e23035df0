"""Reach: the finished radii a section can be bent to and held to on a machine (every feed taken
from a curve goes through curve.feed_within_reach, which asks here).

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

from rbcnc.text.numbers import INCH, radius_range, shop

from .materials import FormingError
from .solve import root

if TYPE_CHECKING:
    from .prior import Prior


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
