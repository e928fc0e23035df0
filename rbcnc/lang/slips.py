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
# A section as a catalogue writes it: SECTION TUBE 40x20x2, SECTION RHS 40 x 20 x 2, SECTION 40x20x2
_DIMENSION = r"\d++(?:\.\d*+)?+|\.\d++"
_SECTION_SIZE = re.compile(r"^[ \t]*(?:N[ \t]*\d+[ \t]+)?SECTION[ \t]+(?:([A-Za-z][A-Za-z ]*?)[ \t]+)?"
                           rf"((?:{_DIMENSION})(?:[ \t]*+[x×*][ \t]*+(?:{_DIMENSION}))++)[ \t]*+$", re.IGNORECASE)
# a shop's or a catalogue's name for a kind -> rbcnc's kind (a rectangular tube is BOX; a round one is TUBE)
_KIND_WORDS = {"BOX": "BOX", "RHS": "BOX", "SHS": "BOX", "RECTANGULAR TUBE": "BOX", "SQUARE TUBE": "BOX",
               "HOLLOW": "BOX", "TUBE": "TUBE", "CHS": "TUBE", "PIPE": "TUBE", "ROUND TUBE": "TUBE",
               "RECT": "RECT", "FLAT": "RECT", "BAR": "RECT", "FLAT BAR": "RECT", "Z": "Z", "CHANNEL": "CHANNEL",
               "U": "CHANNEL", "C": "CHANNEL", "UPN": "CHANNEL", "TEE": "TEE", "T": "TEE", "ANGLE": "ANGLE",
               "L": "ANGLE"}
_KIND_DIMS = {"RECT": ("H", "B"), "Z": ("H", "B", "T"), "CHANNEL": ("H", "B", "T"), "TEE": ("H", "B", "T"),
              "ANGLE": ("H", "B", "T"), "BOX": ("H", "B", "T"), "TUBE": ("D", "T")}
_NAMED_WORD = re.compile(r"(?<![A-Za-z0-9_#<])([RZQLAFPEUCH])[ \t]*=[ \t]*(?=[-+.\d\[#])", re.IGNORECASE)
_CODE_LINE = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*\d+[ \t]*)?[GM][ \t]*\d", re.IGNORECASE)  # a block of words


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


def _section_size(code: str) -> Slip | None:
    """``SECTION TUBE 40x20x2``: the kind's own words, and the rectangular tube is BOX."""
    found = _SECTION_SIZE.match(code)
    if found is None:
        return None
    said = " ".join((found.group(1) or "").split()).upper()
    sizes = [part for part in re.split(r"[ \t]*[x×*][ \t]*", found.group(2).strip(), flags=re.IGNORECASE) if part]
    col = (found.start(1) if found.group(1) else found.start(2)) + 1
    kind = _KIND_WORDS.get(said)
    if kind == "TUBE" and len(sizes) == 3:
        kind = "BOX"  # a tube given as depth x width x wall is a rectangular tube
    if kind is None or len(_KIND_DIMS[kind]) != len(sizes):
        choices = "BOX H= B= T= (a rectangular tube), TUBE D= T= (a round one), Z, CHANNEL, TEE, ANGLE H= B= T=, " \
                  "RECT H= B="
        example = (f"SECTION BOX H={sizes[0]} B={sizes[1]} T={sizes[2]}" if len(sizes) == 3 else
                   f"SECTION TUBE D={sizes[0]} T={sizes[1]}" if len(sizes) == 2 else "SECTION BOX H=40 B=20 T=2")
        what = f"{said} is not a section kind of .rbp" if said and kind is None else \
            "a section is its kind and its named dimensions"
        return Slip("E507", col, what, f"the kinds are {choices}; for example {example}")
    words = " ".join(f"{name}={size}" for name, size in zip(_KIND_DIMS[kind], sizes))
    fixed = f"SECTION {kind} {words}"
    named = {"BOX": " (a rectangular tube)", "TUBE": " (a round tube)"}.get(kind, "")
    message = ("a rectangular tube is SECTION BOX, its dimensions named" if said == "TUBE" and kind == "BOX"
               else f"SECTION {kind} names its dimensions: {' '.join(_KIND_DIMS[kind])}")
    return Slip("E507", col, message, f"write: {fixed}{named} (H: the depth in the bending plane)"
                if "H" in _KIND_DIMS[kind] else f"write: {fixed}{named}")


def find(line: str) -> Slip | None:
    """The first common slip on ``line``, or None (the grammar's own message stands)."""
    code = _code_part(line)
    size = _section_size(code)
    if size is not None:
        return size
    named = _NAMED_WORD.search(code) if _CODE_LINE.match(code) else None
    if named:
        letter = named.group(1).upper()
        fixed = code[: named.start()] + letter + code[named.end():]
        return Slip("E110", named.start(1) + 1, f"{letter}= is not a word: a word is its letter and its value",
                    f"write: {fixed.strip()}")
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
