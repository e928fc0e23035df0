"""The canon's text form: one line per operation, stable and diffable (LinuxCNC's ``rs274 -g``).

Golden tests live on it (tests/golden/).
"""

from __future__ import annotations

from .ops import Op


def _num(value: float) -> str:
    text = f"{value:.3f}"
    return "0.000" if text == "-0.000" else text


def format_op(op: Op) -> str:
    """One line of the trace: ``  12 N20  FEED     Z=650.000 X1=12.500 F=2400.0``."""
    seq = f"N{op.seq}" if op.seq is not None else ""
    parts = [f"{op.line:5d} {seq:<6} {op.kind.upper():<8}"]
    parts.extend(f"{axis}={_num(value)}" for axis, value in op.axes)
    if op.feed is not None:
        parts.append(f"F={op.feed:.1f}")
    if op.seconds is not None:
        parts.append(f"T={op.seconds:.3f}s")
    if op.optional:
        parts.append("optional")
    if op.message is not None:
        parts.append(f"({op.message})")
    if op.adjust is not None:
        a = op.adjust
        parts.append(f"adjust {a.axis}={_num(a.low)}..{_num(a.high)} R={_num(a.radius)}" + (" measure" * a.measure))
    return " ".join(parts).rstrip()


def trace(ops: list[Op]) -> str:
    return "".join(format_op(op) + "\n" for op in ops)
