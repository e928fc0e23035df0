"""Continuous passes on the drives: Z's one set-point, the side roll's set-points streamed ahead of it.

The drive link moves an axis with one set-point at a time (profile position,
the bit-4 handshake): a new set-point is taken once the last is reached, so
an axis whose velocity must change comes to rest first.  A continuous pass
(consecutive G72s: canon operations marked ``blend``) must not stop the
profile with the rolls on it, so the link gives Z one set-point for a run of
the pass — from where it stands to the run's last piece, at one velocity —
and, while Z moves, sends the side roll's set-point of each piece as Z comes
to it, timed to arrive as Z reaches the piece's end.  The side roll is a
small, slow axis: its own rest between two pieces is a few milliseconds of a
step of hundredths of a millimetre, and the geometry (the feed against Z)
is the plan's.

Z's velocity cannot change without a rest, so a run ends where the pass's
pieces ask Z to slow by more than ``RATIO`` (the planner slows the profile
where the side roll could not keep up with a steep ramp): there Z comes to
rest and the next run begins.  A run also ends before an operation the force
loop adjusts or measures: those are moves to rest, as everywhere.
"""

from __future__ import annotations

from rbcnc import canon
from rbcnc.canon import Op

RATIO = 0.8  # the slowest piece of a run is at least this share of its fastest (Z runs at the slowest)
SIDE = ("X1", "X2")


def checked(problems: list) -> list:
    """A streamed piece's problems: all but the side roll's keeping pace with Z (E513). Streamed, the side roll
    moves at its own velocity, never above its rate, and the piece ends when it has arrived; what the monitor
    checks besides (travel, the clamp, the interlocks) holds for every piece as for any move."""
    return [problem for problem in problems if problem.code != "E513"]


def z_velocity(op: Op, rate: float) -> float:
    """mm/s the plan moves Z at in ``op`` (its feed, within the axis' rate)."""
    return min((op.feed or rate * 60) / 60, rate)


def streamed_run(ops: list[Op], start: int, z_now: float, rate: float, held: set[int]) -> int:
    """The end (exclusive) of the run of a continuous pass that streams from ``ops[start]``, Z standing at
    ``z_now``; ``start`` itself when none does (fewer than two pieces).  ``held``: the indices the loop at
    the machine adjusts or measures (each a move to rest)."""
    direction = 0.0
    fastest = slowest = 0.0
    z = z_now
    end = start
    for index in range(start, len(ops)):
        op = ops[index]
        target = op.target("Z")
        if op.kind != canon.FEED or op.adjust is not None or index in held or target is None:
            break
        if any(axis not in ("Z", *SIDE) for axis, _ in op.axes):
            break
        step = target - z
        if abs(step) < 1e-9 or (direction and step * direction < 0):
            break
        velocity = z_velocity(op, rate)
        low, high = min(slowest or velocity, velocity), max(fastest, velocity)
        if low < RATIO * high:
            break
        direction = direction or step
        slowest, fastest, z, end = low, high, target, index + 1
        if not op.blend:  # the pass ends here, at rest
            break
    return end if end - start >= 2 else start


def rests(ops: list[Op], rate: float, z_start: float = 0.0) -> tuple[int, int]:
    """(pieces of continuous passes, set-points Z gets for them on the drives): each set-point is a rest of the
    profile; piece by piece, rest to rest, the two would be equal."""
    pieces = setpoints = 0
    z = z_start
    index = 0
    while index < len(ops):
        op = ops[index]
        end = streamed_run(ops, index, z, rate, set())
        chained = end - index if end > index else int(op.kind == canon.FEED and op.blend)
        pieces += chained
        setpoints += 1 if chained else 0
        for passed in ops[index:max(end, index + 1)]:
            target = passed.target("Z")
            z = z if target is None else target
        index = max(end, index + 1)
    return pieces, setpoints
