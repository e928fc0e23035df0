"""The canon: the one seam between what a program means and what a machine does.

A compiled program is a flat list of small immutable :class:`Op` records, each a
canonical operation with the absolute targets of the axes it moves (mm; kN for
P), its feed (mm/min) or duration, and the source line it came from.  Checking,
dry-run, simulation and the drive link all consume this list and nothing else.
Its text form (text.py) is stable and diffable, in the manner of
LinuxCNC's ``rs274 -g``; golden tests live on it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

AXES = ("Z", "X1", "X2", "U", "P")

# kinds
RAPID = "rapid"  # G0: each axis at its own maximum rate
FEED = "feed"  # G1: coordinated, at `feed` mm/min of Z
DWELL = "dwell"  # G4: `seconds`
CLAMP = "clamp"  # M10: lower roll closed (U), clamp force (P)
UNCLAMP = "unclamp"  # M11: clamp released (P), lower roll open (U)
HOME = "home"  # G28: side rolls to 0, lower roll open, clamp released
STOP = "stop"  # M0 (optional=False) / M1 (optional=True): wait for the operator
END = "end"  # M2 / M30
MESSAGE = "message"  # (MSG, …); (DEBUG, …) and (PRINT, …) with their values, origin "DEBUG" / "PRINT"
VALUE_KINDS = ("DEBUG", "PRINT")

KINDS = (RAPID, FEED, DWELL, CLAMP, UNCLAMP, HOME, STOP, END, MESSAGE)


class Adjust(NamedTuple):
    """An adjustable feed (docs/canon.md): where the machine measures the piece, the loop at the
    machine may send any value of ``low`` … ``high`` for ``axis`` instead of the op's target
    (forming/control.py), aiming at the finished ``radius``.  Check and dry-run check both ends."""

    axis: str  # the side roll
    radius: float  # mm: the finished radius the feed aims at (a pass's own)
    low: float  # mm
    high: float  # mm
    measure: bool = False  # the pass this feed rolls is measured (gauge or operator); the radius sets the next

    def to_json(self) -> dict[str, Any]:
        return {"axis": self.axis, "radius": self.radius, "low": self.low, "high": self.high, "measure": self.measure}


class Aim(NamedTuple):
    """What a piece of a continuous pass aims at where it ends (docs/canon.md): the finished curvature the plan
    gives there, and the side-roll feed a unit of curvature takes there (the slope of the plan's own
    curvature table), so that a gauge along the pass can correct the feed (forming/inline.py)."""

    curvature: float  # 1/mm of finished curvature (0: straight)
    feed_per_curvature: float  # mm of feed per 1/mm of finished curvature (0: none to correct with)

    def to_json(self) -> dict[str, Any]:
        return {"curvature": self.curvature, "feed_per_curvature": self.feed_per_curvature}


class Op(NamedTuple):
    """One canonical operation (immutable; a NamedTuple because a program makes
    one per block and tuples are built three times faster than frozen dataclasses)."""

    kind: str
    line: int
    axes: tuple[tuple[str, float], ...] = ()  # absolute targets, in AXES order
    feed: float | None = None  # mm/min, for FEED
    seconds: float | None = None  # for DWELL
    message: str | None = None  # for MESSAGE and STOP
    optional: bool = False  # M1
    seq: int | None = None  # the block's N number
    origin: str | None = None  # what made it: "G0", "G70", "G72 pass 2/3", …
    # where in the source: the block (for the column, mapped only when asked)
    block: Any = None
    block_col: int = 1
    adjust: Adjust | None = None  # a feed the loop at the machine may move within a checked band
    blend: bool = False  # a FEED of a continuous pass that runs on into the next operation without stopping
    aim: Aim | None = None  # a piece of a continuous pass: the curvature it aims at where it ends, and its slope

    @property
    def column(self) -> int:
        """1-based source column of the word that made this operation."""
        return self.block.column(self.block_col) if self.block is not None else self.block_col

    def target(self, axis: str) -> float | None:
        for name, value in self.axes:
            if name == axis:
                return value
        return None

    def to_json(self) -> dict[str, Any]:
        """The JSON form of an operation (docs/canon.md lists every key)."""
        return {
            "kind": self.kind,
            "line": self.line,
            "column": self.column,
            "seq": self.seq,
            "axes": dict(self.axes),
            "feed": self.feed,
            "seconds": self.seconds,
            "message": self.message,
            "optional": self.optional,
            "origin": self.origin,
            "adjust": None if self.adjust is None else self.adjust.to_json(),
            "blend": self.blend,
            "aim": None if self.aim is None else self.aim.to_json(),
        }


def ordered(targets: dict[str, float]) -> tuple[tuple[str, float], ...]:
    """Targets in the canonical axis order (so traces are stable)."""
    return tuple((axis, targets[axis]) for axis in AXES if axis in targets)


def printed(ops: list[Op]) -> list[dict[str, Any]]:
    """The values a program's DEBUG and PRINT comments gave, in the order they ran: what check, compile, run
    and verify print beside their results (not diagnostics)."""
    return [{"line": op.line, "column": op.column, "kind": op.origin, "text": op.message}
            for op in ops if op.kind == MESSAGE and op.origin in VALUE_KINDS]
