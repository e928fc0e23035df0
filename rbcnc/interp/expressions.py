"""Expression evaluation: a node's value against a parameter store.

The rules of each operator and function are interp/operators.py's.  A node is evaluated by its
closures (interp/closures.py) where they take the common way, else by walking it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rbcnc.lang.ast import Binary, Call, Const, Hole, NamedParam, NumParam, Unary

from .closures import LARGEST, closure, size
from .errors import BlockError
from .operators import EQUAL_WITHIN, binary, call_function, numbered_index
from .params import MAX_NUMBERED

if TYPE_CHECKING:
    from .params import Parameters

__all__ = ["EQUAL_WITHIN", "Evaluator", "binary", "call_function", "numbered_index"]


class Evaluator:
    """Evaluates expression nodes against a parameter store."""

    def __init__(self, params: Parameters) -> None:
        self.params = params
        self._closures: dict[int, tuple[Any, Any]] = {}  # id(node) -> (node, its closure or None): nodes live on

    def value(self, node: Any, numbers: tuple[float, ...]) -> float:  # node: an Expr
        """The node's value, by its closure (interp/closures.py) where it has one and takes the common way;
        else by walking it (:meth:`exact`), which gives the value or the language's diagnostic."""
        entry = self._closures.get(id(node))
        if entry is None:
            entry = self._closures[id(node)] = (node, closure(node) if size(node) <= LARGEST else None)
        made = entry[1]
        if made is not None:
            try:
                return made(numbers, self.params)
            except Exception:  # noqa: BLE001 - not the common way: the walk below says what it is
                pass
        return self.exact(node, numbers)

    def exact(self, node: Any, numbers: tuple[float, ...]) -> float:  # node: an Expr
        """The node's value by walking it: the language's rules, each error at its operator's column."""
        cls = node.__class__
        if cls is Hole:
            return numbers[node.slot]  # type: ignore[no-any-return]  # (node is Any: the hot path dispatches on class)
        if cls is Const:
            return node.value  # type: ignore[no-any-return]
        if cls is Binary:
            return binary(node.op, self.exact(node.left, numbers), self.exact(node.right, numbers), node.col)
        if cls is NumParam:
            return self.params.numbered[numbered_index(self.exact(node.number, numbers), node.col)]
        if cls is NamedParam:
            return self.params.read_named(node.name, node.col)
        if cls is Unary:
            operand = self.exact(node.operand, numbers)
            return -operand if node.op == "-" else operand
        if cls is Call and node.func == "EXISTS":
            return self.exists(node, numbers)
        if cls is Call:
            args = tuple(self.exact(arg, numbers) for arg in node.args)
            return call_function(node.func, args, node.col)
        raise AssertionError(f"not an expression: {node!r}")

    def exists(self, node: Call, numbers: tuple[float, ...]) -> float:
        """``EXISTS[#<name>]``: 1 where the named parameter is set, else 0 (LinuxCNC).  ``EXISTS[#n]``: 1 where
        ``#n`` is a parameter (a whole number in 1 … #5000); the number itself is read as any expression is."""
        (arg,) = node.args
        if arg.__class__ is NamedParam:
            return 1.0 if self.params.is_set(arg.name) else 0.0
        if arg.__class__ is NumParam:
            index = self.exact(arg.number, numbers)
            return 1.0 if index.is_integer() and 1.0 <= index <= MAX_NUMBERED else 0.0
        raise BlockError("E303", node.col, "EXISTS asks of a parameter: EXISTS[#<name>] or EXISTS[#n]",
                         "give the parameter itself, as EXISTS[#<radius>]")
