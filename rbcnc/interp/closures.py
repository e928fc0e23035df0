"""Expressions made into closures: a call for each operator, its numbers taken inline.

A template's expression is evaluated once for every line of its shape, thousands of times in a
program from a drawing.  Walking its nodes (:meth:`Evaluator.exact`) costs a call per node and a
check per result; ``[#1 * 7 + 423.656]`` is eleven calls.  Made into closures once per node, with a
number (a hole, a constant) or ``#`` of a number taken inline by the operator above it, it is three.

A closure takes only the common way: finite results of ``+ - * /``, a ``#`` of a whole number in
range, and the functions and operators it hands to the evaluator's own ``binary`` and
``call_function``.  Anything else (a result that is not finite, a division by zero, ``#2.5``, an
unset ``#<name>``) raises, and :meth:`Evaluator.value` evaluates the node again by walking it, which
gives the value or the diagnostic the language defines.  So a closure never decides a value or an
error of its own; ``tests/test_expressions.py`` holds the two ways equal on random expressions.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rbcnc.lang.ast import Binary, Call, Const, Hole, NamedParam, NumParam, Unary

from .operators import binary, call_function
from .params import MAX_NUMBERED

if TYPE_CHECKING:
    from .params import Parameters

Closure = Callable[[tuple[float, ...], "Parameters"], float]

LARGEST = 64  # nodes: a larger expression is walked (its closures would nest as deep as it does)

_ARITHMETIC = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv}
_TOP = float(MAX_NUMBERED)


class Irregular(Exception):
    """Not the common way: walk the node instead."""


def size(node: Any) -> int:
    """Nodes in an expression, counted no further than LARGEST + 1."""
    count = 0
    stack = [node]
    while stack and count <= LARGEST:
        item = stack.pop()
        count += 1
        cls = item.__class__
        if cls is Binary:
            stack += (item.left, item.right)
        elif cls is NumParam:
            stack.append(item.number)
        elif cls is Unary:
            stack.append(item.operand)
        elif cls is Call:
            stack += item.args
    return count


def closure(node: Any) -> Closure:
    """The node as a closure ``(numbers, params) -> value`` (see the module's docstring)."""
    cls = node.__class__
    if cls is Hole:
        slot = node.slot
        return lambda n, p: n[slot]
    if cls is Const:
        value = node.value
        return lambda n, p: value
    if cls is NumParam:
        return _param(node.number)
    if cls is NamedParam:
        name, col = node.name, node.col
        return lambda n, p: p.read_named(name, col)
    if cls is Unary:
        inner = closure(node.operand)
        if node.op == "-":
            return lambda n, p: -inner(n, p)
        return inner
    if cls is Call and node.func == "EXISTS":  # asks of a parameter, not its value: the walk answers it
        return _walk
    if cls is Call:
        args = tuple(closure(arg) for arg in node.args)
        func, col = node.func, node.col
        return lambda n, p: call_function(func, tuple([arg(n, p) for arg in args]), col)
    if cls is Binary:
        return _binary(node)
    raise AssertionError(f"not an expression: {node!r}")


def _walk(n: tuple[float, ...], p: Parameters) -> float:
    raise Irregular


def _param(number: Any) -> Closure:
    """``#number``: a whole number in 1 … MAX_NUMBERED, read inline when it is a hole."""
    if number.__class__ is Hole:
        slot = number.slot

        def hole_param(n: tuple[float, ...], p: Parameters) -> float:
            index = n[slot]
            if index.is_integer() and 1.0 <= index <= _TOP:
                return p.numbered[int(index)]
            raise Irregular

        return hole_param
    inner = closure(number)

    def param(n: tuple[float, ...], p: Parameters) -> float:
        index = inner(n, p)
        if index.is_integer() and 1.0 <= index <= _TOP:
            return p.numbered[int(index)]
        raise Irregular

    return param


def _binary(node: Any) -> Closure:
    """An operator; + - * / inline, with their operands inline where they are numbers."""
    arithmetic = _ARITHMETIC.get(node.op)
    left, right = node.left, node.right
    if arithmetic is None:  # MOD, **, comparisons, logic: the evaluator's own rules
        op, col = node.op, node.col
        a, b = closure(left), closure(right)
        return lambda n, p: binary(op, a(n, p), b(n, p), col)
    o = arithmetic
    lcls, rcls = left.__class__, right.__class__
    if rcls is Hole or rcls is Const:
        right_slot = right.slot if rcls is Hole else -1
        right_value = right.value if rcls is Const else 0.0
        if lcls is Hole or lcls is Const:
            left_slot = left.slot if lcls is Hole else -1
            left_value = left.value if lcls is Const else 0.0

            def numbers_only(n: tuple[float, ...], p: Parameters) -> float:
                r = o(n[left_slot] if left_slot >= 0 else left_value, n[right_slot] if right_slot >= 0 else right_value)
                if r - r:  # inf or nan: not finite
                    raise Irregular
                return r  # type: ignore[no-any-return]

            return numbers_only
        a = closure(left)

        def number_right(n: tuple[float, ...], p: Parameters) -> float:
            r = o(a(n, p), n[right_slot] if right_slot >= 0 else right_value)
            if r - r:
                raise Irregular
            return r  # type: ignore[no-any-return]

        return number_right
    a, b = closure(left), closure(right)

    def both(n: tuple[float, ...], p: Parameters) -> float:
        r = o(a(n, p), b(n, p))
        if r - r:
            raise Irregular
        return r  # type: ignore[no-any-return]

    return both
