"""The AST of one block, as small immutable nodes that keep their column.

A line is parsed once per *shape*: the line with its numbers lifted out (see
``rbcnc.lang.shape``).  The parse of a shape is a :class:`Template`, shared by
every line of that shape; a :class:`Block` is one line: its template, its
numbers and its line number.  Numbers in a template are :class:`Hole` nodes
indexing ``Block.numbers``; numbers that are part of the shape (``X1=``,
``#1=``) are :class:`Const`.  Columns in a template are columns of the shape;
``Block.column`` maps them back to the source line.  Nodes are few (one set
per shape) and are NamedTuples, which keeps `import` fast; blocks are many
and are slotted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

_N = TypeVar("_N")


def _same(self: tuple[Any, ...], other: object) -> bool:
    """Nodes are equal when they are of one kind and their fields are equal (never a Const and a Hole)."""
    return type(self) is type(other) and tuple.__eq__(self, other)


def _differ(self: tuple[Any, ...], other: object) -> bool:
    return not _same(self, other)


def _hash(self: tuple[Any, ...]) -> int:
    return hash((type(self).__name__, tuple.__hash__(self)))


def _node(cls: type[_N]) -> type[_N]:
    """An AST node: a NamedTuple (immutable, made in microseconds at import where a frozen dataclass takes
    most of a millisecond: 18 of them were a tenth of rbcnc's start-up) that equals only its own kind."""
    cls.__eq__ = _same  # type: ignore[assignment,method-assign]
    cls.__ne__ = _differ  # type: ignore[assignment,method-assign]
    cls.__hash__ = _hash  # type: ignore[assignment,method-assign]
    return cls


@_node
class Const(NamedTuple):
    value: float
    col: int


@_node
class Hole(NamedTuple):
    """A number lifted out of the line: ``Block.numbers[slot]``."""

    slot: int
    col: int


@_node
class NumParam(NamedTuple):
    """``#n``; ``number`` is an expression (``#[#1+1]``, ``##2`` are allowed)."""

    number: Expr
    col: int


@_node
class NamedParam(NamedTuple):
    """``#<name>``; ``name`` is normalised (blanks removed, lower case)."""

    name: str  # a leading "_" makes it global (docs/language.md)
    col: int


@_node
class Unary(NamedTuple):
    op: str  # "-" or "+"
    operand: Expr
    col: int


@_node
class Binary(NamedTuple):
    op: str  # "+", "-", "*", "/", "MOD", "**", "EQ" … "XOR"
    left: Expr
    right: Expr
    col: int


@_node
class Call(NamedTuple):
    """``FUNC[x]``, or ``ATAN[y]/[x]`` with two arguments."""

    func: str  # upper case
    args: tuple[Expr, ...]
    col: int


Expr = Const | Hole | NumParam | NamedParam | Unary | Binary | Call


@_node
class Word(NamedTuple):
    """``G1``, ``Z[#1*2]``, or an extended address ``X1=12.5`` (letter "X1")."""

    letter: str
    value: Expr
    col: int


@_node
class Words(NamedTuple):
    words: tuple[Word, ...]


@_node
class Assign(NamedTuple):
    target: NumParam | NamedParam
    value: Expr
    col: int


@_node
class Str(NamedTuple):
    text: str
    col: int


@_node
class Name(NamedTuple):
    text: str  # upper case
    col: int


@_node
class Field(NamedTuple):
    """A named field of a setup statement: ``H=40``, ``YIELD=[#1]``."""

    name: str  # upper case
    value: Expr
    col: int


@_node
class Setup(NamedTuple):
    keyword: str  # MACHINE, MATERIAL, SECTION, STOCK, CURVE, TOLERANCE
    head: Str | Name | None
    items: tuple[Field | Expr, ...]
    col: int


@_node
class Computed(NamedTuple):
    """The label of ``O[#<n> + 1] call`` or ``O#<n> call``: the subroutine's number, worked out when the call runs."""

    expr: Expr


@_node
class OWord(NamedTuple):
    """``O<label> keyword values…``; ``keyword`` is None for ``O1001`` alone."""

    label: Const | Hole | str | Computed  # a number node, a normalised name "frame", or a computed number
    keyword: str | None  # lower case
    args: tuple[Expr, ...]
    col: int
    keyword_col: int


@_node
class Message(NamedTuple):
    """An operator message ``(MSG, text)``, or ``(DEBUG, text)`` / ``(PRINT, text)``, whose parameters
    (``#1``, ``#<name>``) are replaced by their values when the block runs."""

    text: str
    col: int
    kind: str = "MSG"  # "MSG", "DEBUG" or "PRINT"


Body = Words | Assign | Setup | OWord | None


@_node
class Template(NamedTuple):
    """The parse of one line shape."""

    body: Body
    delete: bool = False
    seq: Const | Hole | None = None
    seq_col: int = 0


@dataclass(slots=True)
class Block:
    """One line of the program: a template filled with this line's numbers."""

    line: int
    template: Template
    numbers: tuple[float, ...]
    source: str = ""  # the source line, to map columns back (only on demand)
    messages: tuple[Message, ...] = ()  # operator messages (MSG, …) of this line

    @property
    def offsets(self) -> tuple[tuple[int, int], ...]:
        """(shape column, extra width) of each hole: where the shape is shorter."""
        from .shape import shape_of

        # a lifted number, or a comment the shape holds as "()": the only ways a shape is shorter than its line
        return shape_of(self.source).offsets if self.numbers or "(" in self.source or ";" in self.source else ()

    def literal(self, node: Hole | Const) -> float:
        """The value of a number in this block: a hole (this line's number) or a constant.
        The interpreter's hot paths inline this; everything else calls it."""
        return self.numbers[node.slot] if isinstance(node, Hole) else node.value

    def column(self, shape_col: int) -> int:
        """The source column of a template column."""
        if shape_col <= 1:  # no number lies before the first column (a cycle's code, as a rule: no shape asked)
            return shape_col
        col = shape_col
        for hole_col, extra in self.offsets:
            if hole_col < shape_col:
                col += extra
            else:
                break
        return col


def concrete(node: Any, block: Block) -> Any:
    """``node`` with holes filled from ``block`` and columns of the source line.

    For tests and tools; the interpreter reads templates directly.
    """
    if isinstance(node, Hole):
        return Const(block.numbers[node.slot], block.column(node.col))
    names = getattr(type(node), "_fields", None)
    if names is None:  # not a node
        return tuple(concrete(item, block) for item in node) if isinstance(node, tuple) else node
    changes = {}
    for name in names:
        value = getattr(node, name)
        if name in ("col", "keyword_col", "seq_col") and isinstance(value, int) and value:
            changes[name] = block.column(value)
        elif isinstance(value, tuple):
            changes[name] = concrete(value, block)
    return node._replace(**changes)
