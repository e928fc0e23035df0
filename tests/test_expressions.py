import math

import pytest

from rbcnc.interp.compile import compile_source
from rbcnc.interp.errors import BlockError
from rbcnc.interp.expressions import binary, call_function


def moves(source: str):
    """The compiled moves of ``source``, clamped first (Z moves only when clamped)."""
    result = compile_source("M10\n" + source)
    assert result.errors == 0, result.diagnostics
    return result.ops[1:]


def value_of(expr: str) -> float:
    return moves(f"G0 Z[{expr}]\n")[0].target("Z")


@pytest.mark.parametrize(
    "expr, expected",
    [
        ("1 + 2 * 3", 7),
        ("[1 + 2] * 3", 9),
        ("2 ** 3 ** 2", 64),  # left to right, as LinuxCNC
        ("-2 ** 2", 4),  # unary minus binds to its operand
        ("8 / 4 / 2", 1),
        ("10 MOD 4", 2),
        ("-10 MOD 4", 2),
        ("10 MOD -4", 2),
        ("1 + 1 EQ 2", 1),
        ("1 EQ 1 AND 0", 0),
        ("0 OR 2", 1),
        ("1 XOR 0", 1),
        ("1 XOR 1", 0),
        ("2 GT 1 EQ 1", 1),  # comparisons chain left to right
        ("0.1 + 0.2 EQ 0.3", 1),
        ("1 EQ 1.000002", 0),
        ("[0.1 + 0.2] LE 0.3", 1),  # LE and GE within the tolerance of EQ, as LinuxCNC's execute_binary2
        ("0.3 GE [0.1 + 0.2]", 1),
        ("1.000002 LE 1", 0),
        ("[0.1 + 0.2] GT 0.3", 1),  # GT and LT strict
        ("0.3 LT [0.1 + 0.2]", 1),
        ("SIN[90]", 1),
        ("COS[180]", -1),
        ("ATAN[1]/[0]", 90),
        ("ATAN[0]/[-1]", 180),
        ("ACOS[-1]", 180),
        ("FIX[2.9]", 2),
        ("FUP[2.1]", 3),
        ("ROUND[0.5]", 1),
        ("ROUND[-0.5]", -1),
        ("ROUND[1.4999]", 1),
        ("ABS[-0]", 0),
    ],
)
def test_expression_values(expr, expected):
    assert value_of(expr) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    "op, a, b, code",
    [("/", 1, 0, "E301"), ("MOD", 1, 0, "E301"), ("**", -8, 0.5, "E302"), ("**", 0, -1, "E301"), ("**", 10, 400, "E306")],
)
def test_binary_errors(op, a, b, code):
    with pytest.raises(BlockError) as caught:
        binary(op, a, b, col=7)
    assert caught.value.code == code and caught.value.col == 7


@pytest.mark.parametrize(
    "name, x, code",
    [("SQRT", -1, "E302"), ("LN", 0, "E302"), ("LN", -3, "E302"), ("ASIN", 1.5, "E302"), ("ACOS", -2, "E302"),
     ("EXP", 1000, "E306"), ("FOO", 1, "E303")],
)
def test_function_errors(name, x, code):
    with pytest.raises(BlockError) as caught:
        call_function(name, (x,), col=3)
    assert caught.value.code == code


def test_trig_is_in_degrees():
    assert call_function("TAN", (45.0,), 1) == pytest.approx(1.0)
    assert call_function("ASIN", (0.5,), 1) == pytest.approx(30.0)
    assert math.isclose(call_function("ATAN", (-1.0, -1.0), 1), -135.0)


def test_numbered_parameters_default_to_zero_and_named_do_not():
    assert moves("G0 Z#77\n")[0].target("Z") == 0
    result = compile_source("G0 Z#<never>\n")
    assert [d.code for d in result.diagnostics] == ["E304"]


def test_locals_are_per_call_and_globals_shared():
    source = """O<s> sub
  #<x> = 5
  #<_seen> = #1
O<s> endsub
#<x> = 1
O<s> call [9]
G0 Z#<x> X1=#<_seen>
G0 Z#1
"""
    ops = moves(source)
    assert ops[0].axes == (("Z", 1.0), ("X1", 9.0))
    assert ops[1].target("Z") == 0  # #1 restored after the call


def test_sub_cannot_read_the_callers_locals():
    source = "O<s> sub\n  G0 Z#<x>\nO<s> endsub\n#<x> = 1\nO<s> call\n"
    codes = [d.code for d in compile_source(source).diagnostics]
    assert codes == ["E304"]


def test_every_loop_kind_counts_its_body_runs_against_the_limit():
    from rbcnc.interp.interpreter import Options

    loops = {
        "while": "#1 = 0\nO1 while [#1 LT {n}]\n#1 = [#1 + 1]\nO1 endwhile\n",
        "do": "#1 = 0\nO1 do\n#1 = [#1 + 1]\nO1 while [#1 LT {n}]\n",
        "repeat": "O1 repeat [{n}]\n#1 = [#1 + 1]\nO1 endrepeat\n",
    }
    for kind, text in loops.items():
        ok = compile_source(text.format(n=10), options=Options(max_iterations=10))
        over = compile_source(text.format(n=11), options=Options(max_iterations=10))
        assert ok.errors == 0, kind
        assert [d.code for d in over.diagnostics] == ["E308"], kind


def test_recursion_to_depth_64_and_no_deeper():
    text = "O<r> sub\n#1 = [#1 - 1]\nO2 if [#1 GT 0]\nO<r> call [#1]\nO2 endif\nO<r> endsub\nO<r> call [{n}]\n"
    assert compile_source(text.format(n=64)).errors == 0
    assert [d.code for d in compile_source(text.format(n=65)).diagnostics] == ["E307"]


def test_an_argument_out_of_a_functions_domain_is_shown_as_it_is_not_rounded():
    result = compile_source("M10\nG0 Z[ACOS[1.0000001]]\n")
    (diag,) = [d for d in result.diagnostics if d.is_error]
    assert "ACOS[1.0000001] is undefined" in diag.message


def _random_expression(rng, depth: int):
    """A random expression tree of every node kind, with values that reach the irregular cases: zero
    divisors, overflow, #2.5, #0, #6000, an unset #<name>, functions out of their domain."""
    from rbcnc.lang.ast import Binary, Call, Const, Hole, NamedParam, NumParam, Unary

    if depth <= 0 or rng.random() < 0.25:
        kind = rng.random()
        if kind < 0.4:
            return Hole(rng.randrange(4), 1)
        if kind < 0.7:
            return Const(rng.choice((0.0, -0.0, 1.0, 2.0, 2.5, -3.0, 1e200, 5000.0, 5001.0)), 2)
        if kind < 0.85:
            return NumParam(Hole(rng.randrange(4), 3) if rng.random() < 0.5 else Const(rng.choice((1.0, 2.0, 2.5, 0.0)), 3), 4)
        return NamedParam(rng.choice(("set", "unset", "_g")), 5)
    kind = rng.random()
    if kind < 0.6:
        op = rng.choice(("+", "-", "*", "*", "/", "/", "MOD", "**", "EQ", "NE", "GT", "GE", "LT", "LE", "AND", "OR", "XOR"))
        return Binary(op, _random_expression(rng, depth - 1), _random_expression(rng, depth - 1), 6 + depth)
    if kind < 0.75:
        return Unary(rng.choice("-+"), _random_expression(rng, depth - 1), 7)
    if kind < 0.85:
        return NumParam(_random_expression(rng, depth - 1), 8)
    func = rng.choice(("ABS", "SIN", "COS", "TAN", "ASIN", "ACOS", "SQRT", "LN", "EXP", "FIX", "FUP", "ROUND", "ATAN"))
    args = (_random_expression(rng, depth - 1),) * (2 if func == "ATAN" else 1)
    return Call(func, args, 9)


def _outcome(evaluate, node, numbers):
    try:
        return ("value", evaluate(node, numbers))
    except BlockError as error:
        return ("error", error.code, error.col, error.message, error.hint)


def test_an_expression_evaluated_by_its_closures_gives_the_walks_value_or_its_error():
    """interp/closures.py: a closure takes only the common way and leaves the rest to the walk, so the
    two never differ, in value (to the bit, sign of zero too) or in diagnostic."""
    import random

    from rbcnc.interp.expressions import Evaluator
    from rbcnc.interp.params import Parameters

    rng = random.Random(27)
    params = Parameters()
    params.numbered[1], params.numbered[2] = 3.5, -1e300
    params.globals["_g"] = 1e300
    params.frames[-1]["set"] = 0.5
    evaluator = Evaluator(params)
    kinds = set()
    for _ in range(4000):
        node = _random_expression(rng, rng.randrange(1, 5))
        for _ in range(3):
            numbers = tuple(rng.choice((0.0, -0.0, 1.0, 2.0, 2.5, -4.0, 1e300, -1e300, 5000.0, 6000.0)) for _ in range(4))
            fast = _outcome(evaluator.value, node, numbers)
            walked = _outcome(evaluator.exact, node, numbers)
            assert repr(fast) == repr(walked), (node, numbers)
            kinds.add(fast[0] if fast[0] == "value" else fast[1])
    assert {"value", "E301", "E302", "E304", "E305", "E306"} <= kinds  # the irregular ways were all taken


def test_a_deep_expression_is_walked_not_made_into_closures():
    from rbcnc.interp.closures import LARGEST, size

    source = "#1 = 1\nM10\nG0 Z[" + "[" * 40 + "#1" + " + 1]" * 40 + "]\n"
    assert moves(source)[-1].target("Z") == 41.0
    from rbcnc.lang.ast import Binary, Hole

    node = Hole(0, 1)
    for _ in range(LARGEST):
        node = Binary("+", node, Hole(0, 1), 1)
    assert size(node) == LARGEST + 1  # counted no further than that
