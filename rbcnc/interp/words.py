"""What a words block's template says, worked out once per template.

Unknown letters and repeated words depend only on the shape, so they are
found once; the values (and so which G and M codes) are evaluated per block.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from operator import itemgetter
from typing import Any, NamedTuple

from rbcnc.lang.ast import Const, Expr, Hole, NamedParam, Unary, Words

from .codes import AXIS_WORDS, WORD_LETTERS
from .errors import BlockError


@dataclass(slots=True)
class WordsPrep:
    g: tuple[tuple[Expr, int], ...]  # (value node, col) of each G word
    m: tuple[tuple[Expr, int], ...]  # (value node, col) of each M word
    other: tuple[tuple[str, Expr, int], ...]  # (letter, value node, col) of every other word
    error: BlockError | None = None
    simple: bool = False  # only Z X1 X2 U F besides G and M: no word-ownership questions
    plain: Plain | None = None  # a motion block with only numbers in its words (the interpreter's hot path)


Value = tuple[int, Any]  # (slot, sign): the block's number there, signed; (-1, value): a constant;
EXPRESSION = -2  # (EXPRESSION, node): an expression, evaluated (an error in it sends the block the general way)


class Plain(NamedTuple):
    """A block of at most one G word, a number (``-`` allowed), and Z X1 X2 U F, no M: all it leaves to
    decide is its values, so the interpreter takes it in one step (Interpreter._plain) wherever the values
    are a G0 or G1 that needs no check, and leaves every other case to the general path."""

    g: Value | None  # the G word's value (None: the motion mode in force)
    g_col: int
    feed: Value | None
    axes: tuple[tuple[str, int, Any], ...]  # (axis, *Value), in AXIS_WORDS order
    z: bool  # Z is given (a G1 needs it)
    u: bool  # U is given (a G1 refuses it)
    z_col: int  # the columns the general path gives the operation: Z's for a G1 ...
    first_col: int  # ... the first axis word's for a G0
    names: tuple[str, ...] = ()  # with ``pick``: the axes ...
    pick: Callable[[tuple[float, ...]], tuple[float, ...]] | None = None  # ... whose values are these holes, unsigned


def _value(node: Expr) -> Value | None:
    """A node that is a number or a signed number, as a Value; None for any other expression."""
    sign = 1.0
    if node.__class__ is Unary:
        sign = -1.0 if node.op == "-" else 1.0
        node = node.operand
    if node.__class__ is Hole:
        return node.slot, sign
    if node.__class__ is Const:
        return -1, -node.value if sign < 0 else node.value
    return None


def _plain(g: list[tuple[Expr, int]], m: list[tuple[Expr, int]], other: list[tuple[str, Expr, int]]) -> Plain | None:
    if m or len(g) > 1:
        return None
    g_value = _value(g[0][0]) if g else None
    if g and g_value is None:
        return None
    cols = {letter: col for letter, _, col in other}
    values: dict[str, Value] = {letter: _value(node) or (EXPRESSION, node) for letter, node, _ in other}
    axes = tuple((axis, *values[axis]) for axis in AXIS_WORDS if axis in values)
    pick = None
    if len(axes) >= 2 and all(slot >= 0 and sign == 1.0 for _, slot, sign in axes):  # the common move
        pick = itemgetter(*(slot for _, slot, _ in axes))
    return Plain(g_value, g[0][1] if g else 0, values.get("F"), axes, "Z" in values, "U" in values,
                 cols.get("Z", 0), cols[axes[0][0]] if axes else 0, tuple(axis for axis, _, _ in axes), pick)


def _reads_line(node: Any) -> bool:
    """The block reads #<_line> (its own line number): the general path, which says the line, takes it."""
    if node.__class__ is NamedParam:
        return bool(node.name == "_line")
    fields = getattr(type(node), "_fields", None)
    if fields is None:
        return any(_reads_line(item) for item in node) if isinstance(node, tuple) else False
    return any(_reads_line(getattr(node, name)) for name in fields if name != "col")


def prepare(body: Words) -> WordsPrep:
    g, m, other = [], [], []
    seen: dict[str, int] = {}
    error = None
    for word in body.words:
        letter = word.letter
        if letter == "G":
            g.append((word.value, word.col))
            continue
        if letter == "M":
            m.append((word.value, word.col))
            continue
        if letter not in WORD_LETTERS and error is None:
            if len(letter) > 1:
                error = BlockError(
                    "E413", word.col, f"{letter}= is not an extended address", "the extended addresses are X1= and X2="
                )
            elif letter == "X":
                error = BlockError("E401", word.col, "X is not an axis", "the side rolls are X1= and X2=")
            else:
                error = BlockError(
                    "E401",
                    word.col,
                    f"{letter} is not a word of .rbp",
                    "the words are G M F P Q R E L A C H K Z U X1= X2=",
                )
        if letter in seen and error is None:
            error = BlockError(
                "E402", word.col, f"{letter} appears twice in the block", "one value per letter in a block"
            )
        seen[letter] = word.col
        other.append((letter, word.value, word.col))
    simple = all(letter in _SIMPLE for letter, _, _ in other)
    plain = _plain(g, m, other) if simple and error is None and not _reads_line(body) else None
    return WordsPrep(tuple(g), tuple(m), tuple(other), error, simple, plain)


_SIMPLE = frozenset(("Z", "X1", "X2", "U", "F"))
