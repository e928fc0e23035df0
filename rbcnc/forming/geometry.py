"""Geometry of the loaded bend on a four-roll machine (forming.md).

Origin on the profile's neutral axis at the pinch; the side-roll centre at feed
d is (x0 − d·sin α, −c + d·cos α) with c = h/2 + r_s.  Contact of the side roll
with the bent profile gives the loaded neutral radius

    R_loaded(d) = (x0² − 2·x0·d·sin α + d²) / (2·d·cos α) − c
"""

from __future__ import annotations

import math
from typing import NamedTuple


class RollGeometry(NamedTuple):
    upper_diameter: float = 200.0
    lower_diameter: float = 200.0
    side_diameter: float = 104.0
    inclination_deg: float = 25.0
    x0: float = 190.0
    travel: float = 60.0  # side-roll feed range 0 … travel, mm
    accuracy: float = 0.01  # side-roll position accuracy, mm

    @property
    def alpha(self) -> float:
        return math.radians(self.inclination_deg)


def loaded_radius(d: float, depth: float, rolls: RollGeometry) -> float:
    """Loaded neutral radius for side-roll feed ``d`` (mm) and section depth ``depth``."""
    if d <= 0:
        return math.inf
    return contact_radius(d, depth, rolls)


def contact_radius(d, depth: float, rolls: RollGeometry):
    """the contact formula (docs/forming.md) for d > 0; ``d`` may be a number or a numpy array."""
    a = rolls.alpha
    c = depth / 2 + rolls.side_diameter / 2
    x0 = rolls.x0
    return (x0 * x0 - 2 * x0 * d * math.sin(a) + d * d) / (2 * d * math.cos(a)) - c


def feed_for_loaded_radius(radius: float, depth: float, rolls: RollGeometry) -> float:
    """Closed-form inverse of :func:`loaded_radius`: the smaller root of

    d² − 2·d·(x0·sin α + (R + c)·cos α) + x0² = 0.
    """
    if math.isinf(radius):
        return 0.0
    a = rolls.alpha
    c = depth / 2 + rolls.side_diameter / 2
    x0 = rolls.x0
    half_b = x0 * math.sin(a) + (radius + c) * math.cos(a)
    disc = half_b * half_b - x0 * x0
    if disc < 0:
        raise ValueError(f"no feed gives a loaded radius of {radius:g} mm")
    # smaller root, in the cancellation-free form x0² / (half_b + sqrt(disc))
    return x0 * x0 / (half_b + math.sqrt(disc))


def min_loaded_radius(depth: float, rolls: RollGeometry) -> float:
    """Smallest loaded radius: full side-roll travel, and the inner fibre no
    tighter than the upper roll (inner radius >= upper roll radius)."""
    by_travel = loaded_radius(rolls.travel, depth, rolls)
    by_upper_roll = rolls.upper_diameter / 2 + depth / 2
    return max(by_travel, by_upper_roll)


def contact_distance(d: float, rolls: RollGeometry) -> float:
    """Horizontal distance from the pinch to the side-roll centre at feed ``d``:
    how far an end must reach past the pinch for that roll to push on it."""
    return rolls.x0 - d * math.sin(rolls.alpha)


def check_feed(feed: float, rolls: RollGeometry) -> None:
    """A side-roll feed the machine can give: positive and within the travel."""
    from .materials import FormingError

    if not feed > 0:
        raise FormingError(f"a feed must be positive, not {feed:g} mm")
    if feed > rolls.travel:
        raise FormingError(f"feed {feed:g} mm is past the side-roll travel (0 … {rolls.travel:g} mm)")


def contour(s, curvature):
    """The plane curve (x, y) of a line with ``curvature`` (1/mm) at arc lengths ``s``
    (numpy arrays), from the origin along +x: trapezoidal integration of the
    angle, then of its cosine and sine."""
    import numpy as np

    ds = np.diff(s)
    theta = np.concatenate([[0.0], np.cumsum((curvature[1:] + curvature[:-1]) / 2 * ds)])
    x = np.concatenate([[0.0], np.cumsum((np.cos(theta[1:]) + np.cos(theta[:-1])) / 2 * ds)])
    y = np.concatenate([[0.0], np.cumsum((np.sin(theta[1:]) + np.sin(theta[:-1])) / 2 * ds)])
    return x, y
