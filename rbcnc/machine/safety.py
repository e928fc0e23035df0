"""Limits and interlocks, checked in one place.

`rbcnc check` runs every compiled operation through :class:`Monitor` (checking
is running, stopped before motion) and the executors — the simulated machine
and the drive link — run the same monitor on each operation before they move.

- travel: every target within the axis' limits of the machine profile;
- rate: a G1 no faster than Z's maximum rate, and side rolls that follow Z no
  faster than theirs;
- interlocks: Z moves only when clamped (lower roll closed, U = 0, and P at
  least the feeding minimum); the lower roll never opens while a side roll is
  loaded;
- the stock: Z (the material coordinate at the pinch) stays on the profile.
"""

from __future__ import annotations

from typing import NamedTuple

from rbcnc import canon
from rbcnc.canon import FEED, RAPID, Op

from .motion import start_position
from .profile import MachineProfile

EPS = 1e-9


class Problem(NamedTuple):
    code: str  # E512 stock, E513 travel/rate, E514 interlock
    message: str
    hint: str | None = None
    axis: str | None = None


class Monitor:
    """Follows the canon from the machine's start state and says what is unsafe."""

    def __init__(self, profile: MachineProfile, stock_length: float | None = None) -> None:
        self.profile = profile
        self.stock_length = stock_length
        self.position = start_position(profile)
        self._bounds = {axis: (lim.min - EPS, lim.max + EPS) for axis, lim in profile.axes.items()}
        self._z_rate = profile.axes["Z"].rate * 60  # mm/min
        self._feeding = profile.feeding_minimum - EPS
        self._side_limit = {side: profile.axes[side].rate + EPS for side in ("X1", "X2")}

    def clamped(self) -> bool:
        return self.position["U"] <= EPS and self.position["P"] >= self._feeding

    def problems(self, op: Op) -> list[Problem]:
        """What is wrong with ``op`` from the current state (does not apply it)."""
        found: list[Problem] = []
        pos = self.position
        bounds = self._bounds
        targets = {}
        for axis, target in op.axes:
            targets[axis] = target
            low, high = bounds[axis]
            if not low <= target <= high:  # NaN fails this too
                limits = self.profile.axes[axis]
                unit = "kN" if axis == "P" else "mm"
                found.append(Problem("E513", f"{axis}={target:g} is past its travel ({limits.min:g} … {limits.max:g} {unit})", None, axis))
        adjust = op.adjust
        if adjust is not None:  # the loop may send any feed of the band: both ends within the travel
            low, high = bounds.get(adjust.axis, (0.0, -1.0))
            if not (low <= adjust.low <= adjust.high <= high and adjust.low <= targets.get(adjust.axis, adjust.low)
                    <= adjust.high):
                limits = self.profile.axes.get(adjust.axis)
                shown = f"{limits.min:g} … {limits.max:g} mm" if limits is not None else "no such axis"
                found.append(Problem("E513", f"the band {adjust.axis}={adjust.low:g} … {adjust.high:g} the loop may "
                                     f"send is past its travel ({shown}) or does not hold the planned feed", None,
                                     adjust.axis))
        z = targets.get("Z")
        if z is not None and abs(z - pos["Z"]) > EPS:
            if not self.clamped():
                found.append(
                    Problem(
                        "E514",
                        f"Z moves while the profile is not clamped (U={pos['U']:g} mm, P={pos['P']:g} kN)",
                        f"clamp first: M10 (or G70), at least {self.profile.feeding_minimum:g} kN with the lower roll closed",
                        "Z",
                    )
                )
            if self.stock_length is not None and not -EPS <= z <= self.stock_length + EPS:
                found.append(Problem("E512", f"Z{z:g} rolls past the end of the stock (0 … {self.stock_length:g} mm)", None, "Z"))
        if op.kind == canon.FEED and op.feed is not None:
            self._feed_rates(op, targets, found)
        u = targets.get("U")
        if u is not None and u > pos["U"] + EPS and op.kind != canon.HOME:
            loaded = [s for s in ("X1", "X2") if max(pos[s], targets.get(s, 0.0)) > EPS]
            if loaded:
                found.append(
                    Problem(
                        "E514",
                        f"the lower roll opens while {' and '.join(loaded)} {'is' if len(loaded) == 1 else 'are'} loaded",
                        "bring the side rolls to 0 first (G28 does)",
                        "U",
                    )
                )
        return found

    def _feed_rates(self, op: Op, targets: dict, found: list) -> None:
        pos = self.position
        z_rate = self._z_rate
        if op.feed is None:  # (the caller checked: said again for the type checker)
            return
        if op.feed > z_rate + EPS:
            found.append(Problem("E513", f"F{op.feed:g} is faster than Z's maximum of {z_rate:g} mm/min", None, "Z"))
        distance = abs(targets.get("Z", pos["Z"]) - pos["Z"])
        if distance <= EPS:
            return
        seconds = distance / (min(op.feed, z_rate) / 60)
        for side in ("X1", "X2"):
            target = targets.get(side)
            if target is None:
                continue
            rate = abs(target - pos[side]) / seconds
            limit = self.profile.axes[side].rate
            if rate > limit + EPS:
                found.append(
                    Problem(
                        "E513",
                        f"{side} would have to move at {rate:.3g} mm/s to follow Z; its maximum is {limit:g} mm/s",
                        "lower F or spread the taper over more Z",
                        side,
                    )
                )

    def passes(self, op: Op) -> bool:
        """True when :meth:`problems` would find nothing wrong with ``op``, a G0 or G1 with no band to check
        that moves no U: the common move checked inline (a check runs this over every operation); False says
        only "ask problems()", which is the one that says what is wrong.  Its arithmetic is problems()'s, step
        for step, so that the two agree at every boundary."""
        kind = op.kind
        if (kind != FEED and kind != RAPID) or op.adjust is not None:
            return False
        pos = self.position
        bounds = self._bounds
        z = x1 = x2 = None
        for axis, target in op.axes:
            low, high = bounds[axis]
            if not low <= target <= high:
                return False
            if axis == "Z":
                z = target
            elif axis == "X1":
                x1 = target
            elif axis == "X2":
                x2 = target
            elif axis == "U":
                return False
        distance = 0.0
        if z is not None:
            distance = abs(z - pos["Z"])
            if distance > EPS:
                if not (pos["U"] <= EPS and pos["P"] >= self._feeding):
                    return False
                stock = self.stock_length
                if stock is not None and not -EPS <= z <= stock + EPS:
                    return False
        feed = op.feed
        if kind == FEED and feed is not None:
            z_rate = self._z_rate
            if feed > z_rate + EPS:
                return False
            if distance > EPS:
                seconds = distance / (min(feed, z_rate) / 60)
                if x1 is not None and abs(x1 - pos["X1"]) / seconds > self._side_limit["X1"]:
                    return False
                if x2 is not None and abs(x2 - pos["X2"]) / seconds > self._side_limit["X2"]:
                    return False
        return True

    def apply(self, op: Op) -> None:
        position = self.position
        for axis, value in op.axes:
            position[axis] = value


def check_ops(ops: list[Op], profile: MachineProfile, stock_length: float | None) -> list[tuple[Op, Problem]]:
    return [(ops[index], problem) for index, problem in check_from(ops, profile, stock_length)[0]]


def check_from(ops: list[Op], profile: MachineProfile, stock_length: float | None, start: int = 0,
               position: dict[str, float] | None = None, marks: frozenset[int] = frozenset()
               ) -> tuple[list[tuple[int, Problem]], dict[int, dict[str, float]]]:
    """Every (operation's index, problem) from ``start`` on, the monitor at ``position`` there (None: the start
    state); and the monitor's position before each operation whose index is in ``marks``, so that a later check of
    the same operations up to one of them goes on from there (interp/resume.py)."""
    monitor = Monitor(profile, stock_length)
    if position is not None:
        monitor.position = dict(position)
    found = []
    seen: dict[int, dict[str, float]] = {}
    passes, here = monitor.passes, monitor.position
    for index in range(start, len(ops)):
        if index in marks:
            seen[index] = dict(here)
        op = ops[index]
        if not passes(op):
            for problem in monitor.problems(op):
                found.append((index, problem))
        for axis, value in op.axes:  # Monitor.apply, inline
            here[axis] = value
    if len(ops) in marks:
        seen[len(ops)] = dict(here)
    return found, seen
