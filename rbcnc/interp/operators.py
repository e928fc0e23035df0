"""The language's operators and functions, with LinuxCNC's semantics: what an expression's value is.

Angles in degrees; EQ/NE compare within 1e-6; comparisons and logic yield 1.0
or 0.0; MOD is never negative (as LinuxCNC's fmod fix-up); ROUND rounds half
away from zero; FIX/FUP are floor/ceiling.  Every error names the column of the
operator or function where it happened.  interp/expressions.py walks a node with
these rules; interp/closures.py hands them what it does not take inline.
"""

from __future__ import annotations

import math
from typing import NoReturn

from .errors import BlockError
from .params import MAX_NUMBERED

EQUAL_WITHIN = 1e-6


def _checked(value: float, col: int) -> float:
    if math.isfinite(value):
        return value
    raise BlockError("E306", col, "result is too large to represent", "check the expression's magnitude")


def _domain(name: str, x: float, col: int, what: str) -> NoReturn:
    shown = f"{x:g}" if float(f"{x:g}") == x else repr(x)  # never rounded into a value that is defined
    raise BlockError("E302", col, f"{name}[{shown}] is undefined: {what}")


def _round(x: float) -> float:
    return float(math.floor(x + 0.5)) if x >= 0 else -float(math.floor(-x + 0.5))


def call_function(name: str, args: tuple[float, ...], col: int) -> float:
    if name == "ATAN":
        y, x = args
        return math.degrees(math.atan2(y, x))
    (x,) = args
    if name == "ABS":
        return abs(x)
    if name == "SIN":
        return math.sin(math.radians(x))
    if name == "COS":
        return math.cos(math.radians(x))
    if name == "TAN":
        return _checked(math.tan(math.radians(x)), col)
    if name == "ASIN":
        if not -1.0 <= x <= 1.0:
            _domain(name, x, col, "the argument must lie in -1 … 1")
        return math.degrees(math.asin(x))
    if name == "ACOS":
        if not -1.0 <= x <= 1.0:
            _domain(name, x, col, "the argument must lie in -1 … 1")
        return math.degrees(math.acos(x))
    if name == "SQRT":
        if x < 0:
            _domain(name, x, col, "the argument must not be negative")
        return math.sqrt(x)
    if name == "LN":
        if x <= 0:
            _domain(name, x, col, "the argument must be positive")
        return math.log(x)
    if name == "EXP":
        try:
            return _checked(math.exp(x), col)
        except OverflowError:
            raise BlockError("E306", col, f"EXP[{x:g}] is too large to represent") from None
    if name == "FIX":
        return float(math.floor(x))
    if name == "FUP":
        return float(math.ceil(x))
    if name == "ROUND":
        return _round(x)
    raise BlockError(
        "E303",
        col,
        f"unknown function {name}",
        "the functions are ABS ACOS ASIN ATAN[y]/[x] COS EXP FIX FUP LN ROUND SIN SQRT TAN",
    )


def binary(op: str, a: float, b: float, col: int) -> float:
    if op == "+":
        return _checked(a + b, col)
    if op == "-":
        return _checked(a - b, col)
    if op == "*":
        return _checked(a * b, col)
    if op == "/":
        if b == 0.0:
            raise BlockError("E301", col, "division by zero")
        return _checked(a / b, col)
    if op == "MOD":
        if b == 0.0:
            raise BlockError("E301", col, "MOD by zero")
        result = math.fmod(a, b)
        return result + abs(b) if result < 0.0 else result
    if op == "**":
        if a < 0.0 and b != int(b):
            raise BlockError("E302", col, f"{a:g} ** {b:g}: a negative number to a fractional power")
        if a == 0.0 and b < 0.0:
            raise BlockError("E301", col, f"0 ** {b:g} divides by zero")
        try:
            return _checked(math.pow(a, b), col)
        except OverflowError:
            raise BlockError("E306", col, f"{a:g} ** {b:g} is too large to represent") from None
    if op == "EQ":
        return 1.0 if abs(a - b) < EQUAL_WITHIN else 0.0
    if op == "NE":
        return 0.0 if abs(a - b) < EQUAL_WITHIN else 1.0
    if op == "GT":
        return 1.0 if a > b else 0.0
    if op == "GE":  # within EQUAL_WITHIN, as EQ (LinuxCNC's execute_binary2): [0.1 + 0.2] GE 0.3 is 1
        return 1.0 if a >= b or abs(a - b) < EQUAL_WITHIN else 0.0
    if op == "LT":
        return 1.0 if a < b else 0.0
    if op == "LE":  # [0.1 + 0.2] LE 0.3 is 1, as LinuxCNC has it
        return 1.0 if a <= b or abs(a - b) < EQUAL_WITHIN else 0.0
    if op == "AND":
        return 1.0 if (a != 0.0 and b != 0.0) else 0.0
    if op == "OR":
        return 1.0 if (a != 0.0 or b != 0.0) else 0.0
    if op == "XOR":
        return 1.0 if ((a != 0.0) != (b != 0.0)) else 0.0
    raise AssertionError(f"operator {op!r} not in the grammar")


def numbered_index(value: float, col: int) -> int:
    index = round(value)
    if abs(value - index) > EQUAL_WITHIN or not 1 <= index <= MAX_NUMBERED:
        raise BlockError(
            "E305",
            col,
            f"parameter #{value:g} does not exist",
            f"numbered parameters are #1 … #{MAX_NUMBERED}",
        )
    return index
