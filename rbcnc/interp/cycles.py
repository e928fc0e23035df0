"""The bending cycles G70, G71, G72 (spec §8): their words, ranges and setup.

This module checks a cycle block completely.  Compiling the cycles into axis
moves is not built yet: a checked cycle emits warning W501, never nothing.
"""

from __future__ import annotations

from .errors import BlockError


def _positive(words: dict, letter: str, code: int, what: str, scale: float = 1.0) -> float | None:
    if letter not in words:
        return None
    value, col = words[letter]
    if not value > 0:
        raise BlockError("E412", col, f"G{code} {letter}{value:g}: {what} must be positive")
    return value * scale


def check_cycle(interp, block, cycle: tuple[int, int], words: dict) -> None:
    code, col = cycle
    setup = interp.setup
    missing = setup.missing_for_cycles()
    if missing:
        raise BlockError(
            "E504",
            col,
            f"G{code} needs {', '.join(missing)} before it",
            'for example: MATERIAL "6063-T5" / SECTION Z H=40 B=20 T=2 / STOCK LENGTH=1300',
        )
    scale = interp.modal.scale
    if code == 70:
        _positive(words, "P", code, "the clamp force")
    elif code == 71:
        if "E" not in words:
            raise BlockError("E411", col, "G71 needs E1 (leading end) or E2 (trailing end)")
        end, ecol = words["E"]
        if end not in (1.0, 2.0):
            raise BlockError("E412", ecol, f"G71 E{end:g}: the end is E1 (leading) or E2 (trailing)")
        if "R" not in words:
            raise BlockError("E411", col, "G71 needs R, the finished radius of the end")
        _positive(words, "R", code, "the radius", scale)
        margin = _positive(words, "Q", code, "the straight edge", scale)
        minimum = setup.machine.min_margin
        if margin is not None and margin < minimum:
            raise BlockError(
                "E511",
                words["Q"][1],
                f"G71 Q{words['Q'][0]:g}: the straight edge must be at least {minimum:g} mm on {setup.machine.name}",
                f"use Q{minimum:g} or more, or leave Q out for the minimum",
            )
        _positive(words, "F", code, "the feed rate")
    else:
        if "R" not in words:
            raise BlockError("E411", col, "G72 needs R, the finished radius (R0 for straight)")
        radius, rcol = words["R"]
        if radius < 0:
            raise BlockError("E412", rcol, f"G72 R{radius:g}: a radius cannot be negative", "R0 means straight")
        if "Q" in words:
            passes, qcol = words["Q"]
            if passes != int(passes) or passes < 1:
                raise BlockError("E412", qcol, f"G72 Q{passes:g}: the number of passes is a whole number >= 1")
        _positive(words, "L", code, "the length", scale)
        _positive(words, "F", code, "the feed rate")
    interp.report(
        block,
        BlockError(
            "W501",
            col,
            f"G{code} is checked but not compiled yet: it makes no moves",
            "cycle compilation is rbcnc issue 4",
        ),
    )
