"""The physical prior: roll geometry + springback of the section.

From side-roll feed d to the loaded radius (forming.md's contact geometry) and
on to the finished radius (springback), and back.  The reachable range of
finished radii follows from the side-roll travel, the upper roll (the inner
fibre can be no tighter than the upper roll) and the elastic limit (a feed
within the side rolls' position accuracy of first yield springs back straight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from .geometry import RollGeometry, check_feed, feed_for_loaded_radius, loaded_radius, min_loaded_radius
from .materials import FormingError, Material
from .sections import Section
from .springback import bend, elastic_limit_curvature, loaded_for_finished


@lru_cache(maxsize=256)
def _max_feed(rolls: RollGeometry, depth: float) -> float:
    return min(rolls.travel, feed_for_loaded_radius(min_loaded_radius(depth, rolls), depth, rolls))


@dataclass(frozen=True, slots=True)
class PhysicalResult:
    feed: float
    loaded_radius: float
    finished_radius: float | None  # None: springs back straight
    neutral_axis: float

    def to_json(self) -> dict:
        return {
            "feed": self.feed,
            "loaded_radius": self.loaded_radius,
            "finished_radius": self.finished_radius,
            "neutral_axis_mm": self.neutral_axis,
        }


@dataclass(frozen=True, slots=True)
class Prior:
    rolls: RollGeometry
    section: Section
    material: Material
    _hash: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # a prior keys every remembered feed, force and reach: its hash is worked out once, not at each (deep) lookup
        object.__setattr__(self, "_hash", hash((self.rolls, self.section, self.material)))

    def __hash__(self) -> int:
        return self._hash

    @property
    def depth(self) -> float:
        return self.section.depth

    def max_feed(self) -> float:
        """The largest usable feed: full travel, or the upper roll's limit."""
        return _max_feed(self.rolls, self.depth)

    def elastic_feed(self) -> float:
        """The feed at which the outer fibre just yields."""
        return feed_for_loaded_radius(1 / elastic_limit_curvature(self.section, self.material), self.depth, self.rolls)

    def result(self, feed: float) -> PhysicalResult:
        check_feed(feed, self.rolls)
        loaded = loaded_radius(feed, self.depth, self.rolls)
        state = bend(self.section, self.material, 1 / loaded)
        finished = None if state.springs_back_straight else 1 / state.finished_curvature
        return PhysicalResult(feed, loaded, finished, state.neutral_axis)

    def finished_radius(self, feed: float) -> float | None:
        return self.result(feed).finished_radius

    def feed_for(self, radius: float) -> float:
        """The feed that gives the finished radius ``radius`` (mm)."""
        if not radius > 0 or not math.isfinite(radius):
            raise FormingError(f"a radius must be positive, not {radius:g} mm")
        kappa = loaded_for_finished(self.section, self.material, 1 / radius)
        return feed_for_loaded_radius(1 / kappa, self.depth, self.rolls)
