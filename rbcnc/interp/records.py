"""What the cycles record beside the canon: the segments they bend and how each feed was found.

Made only by the cycles (imported with them, at the first cycle); the rest of
the interpreter names them for its types alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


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
