"""What the cycles record beside the canon: the segments they bend and how each feed was found.

Made only by the cycles (imported with them, at the first cycle); the rest of
the interpreter names them for its types alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple


class Figure(NamedTuple):
    """A bend as the program gave it: on which face, and by which figures (radius, chord and rise)."""

    face: str = "CENTRE"  # RADIUS in force: INNER, CENTRE or OUTER
    radius: float = 0.0  # on that face, mm
    chord: float | None = None  # on that face, mm (G72 C)
    rise: float | None = None  # on that face, mm (G72 H, or worked out from R and C)
    sweep: float | None = None  # degrees (G72 A, or worked out from the chord)
    to_radius: float | None = None  # G72 K: the radius at the segment's end, on that face (0: straight there)

    @property
    def on_face(self) -> bool:
        return self.face != "CENTRE"

    @property
    def not_centre_radius(self) -> bool:
        """The program's figures are not the centre line's radius (a face, a chord, a changing radius): the
        radius the curve is asked for is worked out from them."""
        return self.on_face or self.chord is not None or self.to_radius is not None

    def words(self) -> str:
        """The words a listing names the bend by: ``R730 inner``, ``C1200 H300``."""
        if self.chord is not None:
            text = f"C{self.chord:g} H{self.rise:g}" if self.rise is not None else f"R{self.radius:g} C{self.chord:g}"
        else:
            text = f"R{self.radius:g}" + (f" K{self.to_radius:g}" if self.to_radius is not None else "")
        return text + {"INNER": " inner", "OUTER": " outer"}.get(self.face, "")

    def to_json(self) -> dict[str, Any]:
        return {"face": self.face.lower(), "radius": self.radius, "chord": self.chord, "rise": self.rise,
                "sweep": self.sweep, "to_radius": self.to_radius}


def chord_and_rise(radius: float, sweep_degrees: float) -> tuple[float, float]:
    """The chord and rise (sagitta) of an arc of ``radius`` and sweep."""
    half = math.radians(sweep_degrees) / 2
    return 2 * radius * math.sin(half), radius * (1 - math.cos(half))


@dataclass(frozen=True, slots=True)
class Segment:
    """A bent stretch of the part, as the program meant it (verify judges it)."""

    line: int
    column: int
    kind: str  # "G72", "G71 E1", "G71 E2"
    target_radius: float  # 0: straight
    start: float  # material coordinate from the leading end, mm
    end: float
    feed: float | None  # side-roll feed of the final pass
    passes: int
    figure: Figure | None = None  # the figures as the program gave them (target_radius is the neutral axis's)


@dataclass(frozen=True, slots=True)
class Explanation:
    radius: float
    feed: float
    curve: str
    regime: str
    fit: str
    what: str
    side_roll_force_kn: float = 0.0  # what the side roll pushes at this feed
    drive_torque_nm: float = 0.0  # what the upper roll's drive gives
    model: Any = field(default=None, compare=False, repr=False)  # the curve model and prediction behind the feed,
    prediction: Any = field(default=None, compare=False, repr=False)  # for the spread (worked out when asked)
    figure: Figure | None = field(default=None, compare=False, repr=False)  # the bend as the program gave it

    def spread(self) -> dict[str, Any] | None:
        """The radius spread to expect (1 σ, mm, with what it comes from); None without a model."""
        if self.model is None or self.prediction is None:
            return None
        from rbcnc.forming.spread import radius_spread

        found: dict[str, Any] = radius_spread(self.model, self.radius, self.prediction)
        return found

    def to_json(self) -> dict[str, Any]:
        spread = self.spread()
        return {"radius": self.radius, "feed": self.feed, "curve": self.curve, "regime": self.regime, "fit": self.fit,
                "what": self.what, "side_roll_force_kN": self.side_roll_force_kn, "drive_torque_Nm": self.drive_torque_nm,
                "spread_mm": None if spread is None else spread["spread_mm"],
                "spread": None if spread is None else spread["spread"]}
