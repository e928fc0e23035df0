"""The AST of one block, as small immutable nodes that keep their column.

A line is parsed once per *shape*: the line with its numbers lifted out (see
``rbcnc.lang.shape``).  The parse of a shape is a :class:`Template`, shared by
every line of that shape; a :class:`Block` is one line: its template, its
numbers and its line number.  Numbers in a template are :class:`Hole` nodes
indexing ``Block.numbers``; numbers that are part of the shape (``X1=``,
``#1=``) are :class:`Const`.  Columns in a template are columns of the shape;
``Block.column`` maps them back to the source line.  Nodes are few (one set
per shape) and carry no __slots__, which keeps `import` fast; blocks are many
and do.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Any


@dataclass(frozen=True)
class Const:
    value: float
    col: int


@dataclass(frozen=True)
class Hole:
    """A number lifted out of the line: ``Block.numbers[index]``."""

    index: int
    col: int


@dataclass(frozen=True)
class NumParam:
    """``#n``; ``index`` is an expression (``#[#1+1]``, ``##2`` are allowed)."""

    index: Expr
    col: int


@dataclass(frozen=True)
class NamedParam:
    """``#<name>``; ``name`` is normalised (blanks removed, lower case)."""

    name: str  # a leading "_" makes it global (docs/language.md)
    col: int


@dataclass(frozen=True)
class Unary:
    op: str  # "-" or "+"
    operand: Expr
    col: int


@dataclass(frozen=True)
class Binary:
    op: str  # "+", "-", "*", "/", "MOD", "**", "EQ" … "XOR"
    left: Expr
    right: Expr
    col: int


@dataclass(frozen=True)
class Call:
    """``FUNC[x]``, or ``ATAN[y]/[x]`` with two arguments."""

    func: str  # upper case
    args: tuple[Expr, ...]
    col: int


Expr = Const | Hole | NumParam | NamedParam | Unary | Binary | Call


@dataclass(frozen=True)
class Word:
    """``G1``, ``Z[#1*2]``, or an extended address ``X1=12.5`` (letter "X1")."""

    letter: str
    value: Expr
    col: int


@dataclass(frozen=True)
class Words:
    words: tuple[Word, ...]


@dataclass(frozen=True)
class Assign:
    target: NumParam | NamedParam
    value: Expr
    col: int


@dataclass(frozen=True)
class Str:
    text: str
    col: int


@dataclass(frozen=True)
class Name:
    text: str  # upper case
    col: int


@dataclass(frozen=True)
class Field:
    """A named field of a setup statement: ``H=40``, ``YIELD=[#1]``."""

    name: str  # upper case
    value: Expr
    col: int


@dataclass(frozen=True)
class Setup:
    keyword: str  # MACHINE, MATERIAL, SECTION, STOCK, CURVE, TOLERANCE
    head: Str | Name | None
    items: tuple[Field | Expr, ...]
    col: int


@dataclass(frozen=True)
class OWord:
    """``O<label> keyword values…``; ``keyword`` is None for ``O1001`` alone."""

    label: Const | Hole | str  # a number node, or a normalised name "frame"
    keyword: str | None  # lower case
    args: tuple[Expr, ...]
    col: int
    keyword_col: int


@dataclass(frozen=True)
class Message:
    """An operator message ``(MSG, text)``."""

    text: str
    col: int


Body = Words | Assign | Setup | OWord | None


@dataclass(frozen=True)
class Template:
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

        return shape_of(self.source).offsets if self.numbers else ()

    def literal(self, node: Hole | Const) -> float:
        """The value of a number in this block: a hole (this line's number) or a constant.
        The interpreter's hot paths inline this; everything else calls it."""
        return self.numbers[node.index] if isinstance(node, Hole) else node.value

    def column(self, shape_col: int) -> int:
        """The source column of a template column."""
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
        return Const(block.numbers[node.index], block.column(node.col))
    if isinstance(node, tuple):
        return tuple(concrete(item, block) for item in node)
    if not is_dataclass(node) or isinstance(node, Block):
        return node
    changes = {}
    for f in fields(node):
        value = getattr(node, f.name)
        if f.name in ("col", "keyword_col", "seq_col") and isinstance(value, int) and value:
            changes[f.name] = block.column(value)
        elif is_dataclass(value) or isinstance(value, tuple):
            changes[f.name] = concrete(value, block)
    return replace(node, **changes)  # type: ignore[type-var]
