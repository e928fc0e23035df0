"""How the axes move, in one place: the start state, trapezoidal moves and the
time each canon operation takes (the simulator, the drive simulator, the drive
link's watchdog and the cycle-time estimate of ``check`` all use these).

Each axis follows a trapezoidal velocity profile from rest to rest (its rate
and acceleration from the profile); a G0 lasts as long as its slowest axis; a
G1 moves Z at the feed and the side rolls with it; G28 brings the side rolls
down first, then opens the lower roll and releases the clamp.
"""

from __future__ import annotations

import math

from rbcnc import canon
from rbcnc.canon import Op

from .profile import MachineProfile


def start_position(profile: MachineProfile) -> dict[str, float]:
    """The machine's start state: Z, X1, X2, P at 0 and the lower roll open."""
    return {"Z": 0.0, "X1": 0.0, "X2": 0.0, "U": profile.open_position, "P": 0.0}


def trapezoid_time(distance: float, rate: float, accel: float) -> float:
    """Time to travel ``distance`` from rest to rest at most ``rate``, ``accel``."""
    distance = abs(distance)
    if distance <= 0:
        return 0.0
    if distance >= rate * rate / accel:
        return distance / rate + rate / accel
    return 2 * math.sqrt(distance / accel)


def trapezoid_position(p0: float, p1: float, rate: float, accel: float, t: float) -> float:
    """Where a trapezoidal move from ``p0`` to ``p1`` is ``t`` seconds after it began."""
    distance = abs(p1 - p0)
    sign = 1.0 if p1 >= p0 else -1.0
    if distance == 0:
        return p1
    if distance >= rate * rate / accel:
        t_acc = rate / accel
        total = distance / rate + t_acc
        if t < t_acc:
            s = 0.5 * accel * t * t
        elif t < total - t_acc:
            s = 0.5 * accel * t_acc * t_acc + rate * (t - t_acc)
        else:
            rest = max(total - t, 0.0)
            s = distance - 0.5 * accel * rest * rest
    else:
        t_half = math.sqrt(distance / accel)
        if t < t_half:
            s = 0.5 * accel * t * t
        else:
            rest = max(2 * t_half - t, 0.0)
            s = distance - 0.5 * accel * rest * rest
    return p0 + sign * min(s, distance)


def home_stages(op: Op) -> tuple[tuple, tuple]:
    """G28's two stages: the side rolls down first, then the lower roll and the clamp."""
    rolls = tuple((a, v) for a, v in op.axes if a in ("X1", "X2"))
    rest = tuple((a, v) for a, v in op.axes if a not in ("X1", "X2"))
    return rolls, rest


def _stage_time(axes_targets, position: dict, profile: MachineProfile) -> float:
    axes = profile.axes
    return max((trapezoid_time(v - position[a], axes[a].rate, axes[a].accel) for a, v in axes_targets), default=0.0)


def blended_time(distance: float, rate: float, accel: float, from_rest: bool, to_rest: bool) -> float:
    """Time of a piece of a continuous pass: at ``rate`` throughout, with half a trapezoid's ramp where it starts
    or ends at rest (a chain of pieces takes the time of one move of their length)."""
    distance = abs(distance)
    if distance <= 0:
        return 0.0
    if from_rest and to_rest:
        return trapezoid_time(distance, rate, accel)
    return distance / rate + (rate / (2 * accel) if from_rest or to_rest else 0.0)


def op_duration(op: Op, position: dict, profile: MachineProfile, after_blend: bool | None = None) -> float:
    """Seconds ``op`` takes from ``position`` (which it does not change).  ``after_blend``: the operation before
    ran on into this one (a continuous pass, Op.blend); None: every move from rest to rest (the drive link's
    deadlines, which its single set-point handshake makes true)."""
    axes = profile.axes
    if op.kind == canon.DWELL:
        return op.seconds or 0.0
    if op.kind == canon.FEED:
        z_from = position["Z"]
        z_to = op.target("Z")
        distance = abs(z_to - z_from) if z_to is not None else 0.0
        z_limits = axes["Z"]
        rate = min((op.feed or z_limits.rate * 60) / 60, z_limits.rate)
        chained = after_blend is not None and (after_blend or op.blend)
        if chained:
            seconds = blended_time(distance, rate, z_limits.accel, not after_blend, not op.blend)
        else:
            seconds = trapezoid_time(distance, rate, z_limits.accel)
        for side in ("X1", "X2"):
            target = op.target(side)
            if target is not None:
                moved = target - position[side]
                seconds = max(seconds, abs(moved) / axes[side].rate if chained else
                              trapezoid_time(moved, axes[side].rate, axes[side].accel))
        return seconds
    if op.kind == canon.HOME:
        rolls, rest = home_stages(op)
        return _stage_time(rolls, position, profile) + _stage_time(rest, position, profile)
    return _stage_time(op.axes, position, profile)


def cycle_time(ops: list[Op], profile: MachineProfile) -> float:
    """The estimated time of a whole canon, operator stops not counted.

    The same times as :func:`op_duration`, with the common kinds inlined: ``check``
    runs this over every program, so it must cost little beside the interpreter."""
    return time_from(ops, profile)[0]


def time_from(ops: list[Op], profile: MachineProfile, start: int = 0,
              state: tuple[float, dict[str, float]] | None = None, marks: frozenset[int] = frozenset()
              ) -> tuple[float, dict[int, tuple[float, dict[str, float]]]]:
    """:func:`cycle_time` from operation ``start`` on, with (time so far, position) ``state`` there; and that
    state before each operation whose index is in ``marks`` (a later estimate of the same operations up to one
    of them goes on from there: interp/resume.py)."""
    timing = {axis: (lim.rate, lim.accel, lim.rate * lim.rate / lim.accel, lim.rate / lim.accel)
              for axis, lim in profile.axes.items()}
    z_rate = profile.axes["Z"].rate
    total, position = (0.0, start_position(profile)) if state is None else (state[0], dict(state[1]))
    sqrt = math.sqrt
    rapid, feed_kind, end = canon.RAPID, canon.FEED, canon.END
    seen: dict[int, tuple[float, dict[str, float]]] = {}
    z_accel = profile.axes["Z"].accel
    at_feed: dict[float | None, tuple[float, float, float]] = {}  # a feed's Z (rate, knee, ramp): a program has few feeds
    previous_blend = start > 0 and ops[start - 1].blend
    for index in range(start, len(ops)):
        if index in marks:
            seen[index] = (total, dict(position))
        op = ops[index]
        kind = op.kind
        if kind == feed_kind and (op.blend or previous_blend):  # a piece of a continuous pass
            total += op_duration(op, position, profile, previous_blend)
            for axis, value in op.axes:
                position[axis] = value
            previous_blend = op.blend
            continue
        previous_blend = False
        if kind == rapid or kind == feed_kind:
            longest = 0.0
            feed = op.feed
            for axis, value in op.axes:
                distance = abs(value - position[axis])
                position[axis] = value
                if distance <= 0.0:
                    continue
                if axis == "Z" and kind == feed_kind:
                    found = at_feed.get(feed)
                    if found is None:
                        z = min((feed or z_rate * 60) / 60, z_rate)
                        found = at_feed[feed] = (z, z * z / z_accel, z / z_accel)
                    rate, knee, ramp = found
                    accel = z_accel
                else:
                    rate, accel, knee, ramp = timing[axis]
                seconds = distance / rate + ramp if distance >= knee else 2 * sqrt(distance / accel)
                if seconds > longest:
                    longest = seconds
            total += longest
            continue
        total += op_duration(op, position, profile)
        for axis, value in op.axes:
            position[axis] = value
        if kind == end:
            return total, seen  # nothing after the end counts: a later estimate resumes no further
    if len(ops) in marks:
        seen[len(ops)] = (total, dict(position))
    return total, seen
