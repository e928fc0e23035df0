"""Common slips in a line that does not parse, said in a person's words with the line corrected.

The grammar can only say which token it did not expect ("unexpected 'mm'").  A
person who wrote ``R1500mm``, ``MATERIAL 6061-T6`` or ``TOLERANCE 0.5%`` meant
something plain, and the fix is one edit: these are recognised on the line as
written (comments aside), and the hint shows the line as it should read.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "inch": 25.4, "deg": None, "°": None}
# The numbers possessive: no digit or dot follows one here, so giving digits back finds nothing new, and a long
# run of digits is read once, not once for every way to split it (a 800-digit line took 3.6 s).
_NUMBER_UNIT = re.compile(r"(?<![\d.])([-+]?(?:\d++(?:\.\d*+)?+|\.\d++))[ \t]*+(mm|cm|m|inch|in|deg|°)(?![A-Za-z0-9_])",
                          re.IGNORECASE)
_TEXT_STATEMENT = re.compile(r"^[ \t]*(?:N[ \t]*\d+[ \t]+)?(MATERIAL|MACHINE|CURVE)[ \t]+([^\"\s(;][^\s(;]*)",
                             re.IGNORECASE)
_PERCENT = re.compile(r"([-+]?(?:\d++(?:\.\d*+)?+|\.\d++))[ \t]*+%")


@dataclass(frozen=True, slots=True)
class Slip:
    code: str
    col: int  # 1-based, on the line
    message: str
    hint: str


def _code_part(line: str) -> str:
    """The line up to its first comment, the same length as the line's start (columns keep)."""
    cut = len(line)
    for mark in ("(", ";"):
        at = line.find(mark)
        if at >= 0:
            cut = min(cut, at)
    return line[:cut]


def find(line: str) -> Slip | None:
    """The first common slip on ``line``, or None (the grammar's own message stands)."""
    code = _code_part(line)
    text = _TEXT_STATEMENT.match(code)
    if text:
        keyword, value = text.group(1).upper(), text.group(2)
        fixed = code[: text.start(2)] + f'"{value}"' + code[text.end(2):]
        return Slip("E115", text.start(2) + 1, f"{keyword} takes a name in quotes",
                    f"write: {fixed.strip()}")
    unit = _NUMBER_UNIT.search(code)
    if unit:
        number, name = unit.group(1), unit.group(2).lower()
        factor = UNITS.get(name)
        if factor is None:
            value, said = number, "angles are in degrees already"
        else:
            value = f"{float(number) * factor:g}" if factor != 1.0 else number
            said = ("lengths are in the program's unit: mm, or inches after G20" if factor == 1.0 else
                    f"{number} {name} is {value} mm; lengths are in mm (or inches after G20)")
        fixed = code[: unit.start()] + value + code[unit.end():]
        return Slip("E114", unit.start(2) + 1, f"a unit after a number: {said}", f"write: {fixed.strip()}")
    percent = _PERCENT.search(code)
    if percent:
        fixed = code[: percent.start()] + percent.group(1) + code[percent.end():]
        return Slip("E114", percent.end(), "a percent sign after a number: the value is in per cent already",
                    f"write: {fixed.strip()}")
    return None
