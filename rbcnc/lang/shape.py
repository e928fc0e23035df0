"""Line shapes: a line with its numbers lifted out.

``G1 Z650 X1=12.5 F2400`` has the shape ``G$ Z$ X1=$ F$`` and the numbers
(650, 12.5, 2400); a comment stands in the shape as ``()`` (its text, and an
operator message in it, belong to the line).  The grammar parses each distinct shape once; every line of
that shape reuses the parse.  Numbers are lifted only where the grammar reads
them as number tokens: not inside comments, strings or ``<names>``, and not
before ``=`` (``X1=``, ``#1=`` keep their digits).  A line holding a ``$`` of
its own is never shaped (``Shape.exact``): it is parsed as it stands.
"""

from __future__ import annotations

import re
from typing import NamedTuple

HOLE = "$"

# A number token the grammar would read (blanks inside it are insignificant,
# docs/language.md), not followed by "=" (possessive, so that "12=" is not split into a
# lifted "1" and a kept "2=").
# That is `digits [blanks . [blanks digits]…]` or `. blanks digits`, where digits are `\d++(?:[ \t]*+\d++)*+`.  It
# is written with its first character a class of its own, [\d.], and the two ways told apart by a lookbehind at
# that character: a pattern that starts so is searched for with a scan of the text for [0-9.] (the regex
# compiler's charset prefix), instead of a match tried at every character (a tenth of the split, a fifth on
# lines of expressions).  tests/test_parse_differential.py holds the two spellings equal.
_DIGITS = r"\d++(?:[ \t]*+\d++)*+"
_NUMBER = rf"([\d.](?:(?<=\d)\d*+(?:[ \t]*+\d++)*+(?:[ \t]*+\.(?:[ \t]*+\d++)*+)?+|(?<=\.)[ \t]*+{_DIGITS}))(?![ \t]*=)"
# In a setup statement a name may hold digits (`SECTION Z1`, `MATERIAL G0`):
# there a number is only lifted where no name character runs into it.
_SETUP_NUMBER = r"(?<![A-Za-z0-9_\-.])" + _NUMBER
_SETUP_LINE = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*\d[\d \t.]*)?(?:MACHINE|MATERIAL|SECTION|STOCK|CURVE|TOLERANCE|RADIUS)", re.I)
_PLAIN = re.compile(_NUMBER)
# Most text has no blank inside a number (no blank between two of [0-9.]): there a number is digits with at most
# one point, and the pattern need not try blanks after every digit run (a quarter of the split's cost).  One scan
# of the text, for a blank with [0-9.] on both sides, says which pattern splits it; both split such text alike.
_TIGHT = re.compile(r"([\d.](?:(?<=\d)\d*+(?:\.\d*+)?+|(?<=\.)\d++))(?![ \t]*=)")
_BLANK_INSIDE = re.compile(r"[ \t](?<=[\d.][ \t])[ \t]*+[\d.]")  # first a class: the engine scans for blanks
_PLAIN_SETUP = re.compile(_SETUP_NUMBER)
# Protected regions first: comments, strings and <names> (each possibly unclosed).
_PROTECTED = r'(\([^)\n]*\)?|;[^\n]*|"(?:[^"\\\n]|\\.)*"?|<[^>\n]*>?)|'
_GUARDED = re.compile(_PROTECTED + _NUMBER)
_GUARDED_SETUP = re.compile(_PROTECTED + _SETUP_NUMBER)
_MSG = re.compile(r"\(\s*(MSG|DEBUG|PRINT)\s*,(.*)\)\Z", re.IGNORECASE | re.DOTALL)
MESSAGE_KINDS = ("MSG", "DEBUG", "PRINT")
SPECIAL = frozenset('(;"<')  # a comment, a string, a name: what a plain line has none of


class Shape(NamedTuple):
    text: str  # the shape: the line with each lifted number replaced by HOLE
    numbers: tuple[str, ...]  # the lifted numbers' source text, in order
    offsets: tuple[tuple[int, int], ...]  # (1-based shape column, extra width) per hole
    messages: tuple[tuple[str, int, str], ...]  # (text, 1-based shape column, "MSG" | "DEBUG" | "PRINT")
    exact: bool = False  # True when nothing was lifted because of a stray HOLE


def fast_shape(line: str) -> tuple[str, list[str]] | None:
    """The shape and numbers of a plain line (no comment, string, name or hole);
    None for any other line, which :func:`shape_of` handles.  The hot path.

    A setup line may get another shape here than from :func:`shape_of`
    (``MATERIAL G$`` for ``MATERIAL G0``); only shape_of's shapes are ever
    cached, so such a shape misses the cache and the line takes the slow path."""
    if not SPECIAL.isdisjoint(line) or HOLE in line:
        return None
    parts = _PLAIN.split(line)
    return HOLE.join(parts[0::2]), parts[1::2]


def fast_shapes(text: str) -> tuple[list[str], list[str]] | None:
    """The whole text's lines shaped as :func:`fast_shape` shapes each plain one, in one pass of the
    regex engine over the text instead of one per line: (each line's shape, every lifted number's text in
    order).  Numbers never span lines, so line *i*'s shape is the *i*-th line of the text with its numbers
    replaced, and its numbers are the next ``shape.count(HOLE)`` of the list.  The shape of a line that is
    not plain (a comment, a string, a name) is not its shape; the caller counts its holes to step over its
    numbers and shapes it with :func:`shape_of`.  None when the text holds a HOLE of its own."""
    if HOLE in text:
        return None
    parts = split_numbers(text)  # text, number, text, number, …
    return HOLE.join(parts[0::2]).split("\n"), parts[1::2]


def split_numbers(text: str) -> list[str]:
    """``_PLAIN.split(text)``: the text between the number tokens and the tokens, alternately."""
    return (_PLAIN if _BLANK_INSIDE.search(text) else _TIGHT).split(text)


def shape_of(line: str) -> Shape:
    """Lift the numbers out of one line (no line terminator)."""
    if HOLE in line:
        return Shape(line, (), (), _messages_exact(line), exact=True)
    setup = _SETUP_LINE.match(line) is not None
    if SPECIAL.isdisjoint(line):
        parts = (_PLAIN_SETUP if setup else _PLAIN).split(line)
        if len(parts) == 1:
            return Shape(line, (), (), ())
        numbers = tuple(parts[1::2])
        text = HOLE.join(parts[0::2])
        return Shape(text, numbers, _offsets(parts), ())
    return _shape_guarded(line, _GUARDED_SETUP if setup else _GUARDED)


def _offsets(parts: list[str]) -> tuple[tuple[int, int], ...]:
    offsets = []
    col = 1
    for i in range(0, len(parts) - 1, 2):
        col += len(parts[i])
        offsets.append((col, len(parts[i + 1]) - 1))
        col += 1
    return tuple(offsets)


def _shape_guarded(line: str, guarded_re: re.Pattern[str]) -> Shape:
    pieces: list[str] = []
    numbers: list[str] = []
    offsets: list[tuple[int, int]] = []
    messages: list[tuple[str, int, str]] = []
    pos = 0
    shape_len = 0
    for match in guarded_re.finditer(line):
        start = match.start()
        pieces.append(line[pos:start])
        shape_len += start - pos
        guarded, number = match.group(1), match.group(2)
        if number is None:
            message = _MSG.match(guarded)
            if message:
                messages.append(_message(message, shape_len + 1))
            # a closed comment stands in the shape as an empty one, so that lines
            # that differ only in their comments share one parse
            empty = "()" if guarded[0] == "(" and guarded.endswith(")") else ";" if guarded[0] == ";" else None
            if empty is not None and len(guarded) > len(empty):
                pieces.append(empty)
                offsets.append((shape_len + len(empty), len(guarded) - len(empty)))
                shape_len += len(empty)
            else:
                pieces.append(guarded)
                shape_len += len(guarded)
        else:
            pieces.append(HOLE)
            numbers.append(number)
            offsets.append((shape_len + 1, len(number) - 1))
            shape_len += 1
        pos = match.end()
    pieces.append(line[pos:])
    return Shape("".join(pieces), tuple(numbers), tuple(offsets), tuple(messages))


def _message(match: re.Match[str], col: int) -> tuple[str, int, str]:
    """(text, column, kind): an operator message's text is trimmed (MSG); a DEBUG or PRINT keeps its text as
    written, as LinuxCNC prints it, its parameters replaced when the block runs."""
    kind = match.group(1).upper()
    text = match.group(2)
    return (text.strip() if kind == "MSG" else text), col, kind


def _messages_exact(line: str) -> tuple[tuple[str, int, str], ...]:
    found = []
    for match in _GUARDED.finditer(line):
        guarded = match.group(1)
        message = _MSG.match(guarded) if guarded else None
        if message:
            found.append(_message(message, match.start() + 1))
    return tuple(found)
