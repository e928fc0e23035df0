"""One-dimensional root finding for the monotone functions of the forming model.

scipy.optimize would do this, but importing it costs about half a second,
more than `rbcnc verify`'s whole start-up budget; the functions here are
monotone and bracketed, where a safeguarded bisection-secant (Illinois) is
exact to the tolerance in a few dozen evaluations.
"""

from __future__ import annotations

from collections.abc import Callable


def root(func: Callable[[float], float], low: float, high: float, xtol: float = 1e-12, rtol: float = 1e-14) -> float:
    """A root of ``func`` in [low, high]; ``func(low)`` and ``func(high)`` differ in sign."""
    f_low, f_high = func(low), func(high)
    if f_low == 0.0:
        return low
    if f_high == 0.0:
        return high
    if (f_low > 0) == (f_high > 0):
        raise ValueError("root is not bracketed")
    side = 0
    for _ in range(200):
        # regula falsi with the Illinois fix, kept inside the bracket
        x = (low * f_high - high * f_low) / (f_high - f_low)
        if not low < x < high:
            x = (low + high) / 2
        fx = func(x)
        if fx == 0.0 or high - low <= xtol + rtol * abs(x):
            return x
        if (fx > 0) == (f_high > 0):
            high, f_high = x, fx
            if side == 1:
                f_low /= 2
            side = 1
        else:
            low, f_low = x, fx
            if side == -1:
                f_high /= 2
            side = -1
    return (low + high) / 2
