"""The shape cache must be invisible: parsing a line by its shape (numbers
lifted out, template reused) gives exactly the AST of parsing the line itself."""

import pathlib

from hypothesis import given, settings
from hypothesis import strategies as st

from rbcnc.lang.ast import Block, Template, concrete
from rbcnc.lang.parser import Parser, parse_shape
from rbcnc.lang.shape import shape_of

from .golden import BAD, OK


def exact(line: str):
    found = parse_shape(line, shaped=False)
    if not isinstance(found, Template):
        return ("error", found.code, found.col)
    return concrete(found, Block(1, found, ()))


def shaped(parser: Parser, line: str):
    found = parser.block(1, line)
    if not isinstance(found, Block):
        return ("error", found.code, found.column)
    return concrete(found.template, found)


def same(line: str, parser: Parser) -> None:
    want, got = exact(line), shaped(parser, line)
    if want.__class__ is tuple and got.__class__ is tuple:  # both errors (a Template is a tuple too: the class)
        # the shape's grammar, which reads "$" as a number, may meet another fault first
        # ("GG0": a malformed number; "GG$": a syntax error)
        return
    assert want == got, line


def corpus_lines():
    lines = []
    for path in OK + BAD:
        lines.extend(pathlib.Path(path).read_text(encoding="utf-8").splitlines())
    for path in pathlib.Path(__file__).parent.parent.joinpath("programs").glob("*.rbp"):
        lines.extend(path.read_text(encoding="utf-8").splitlines())
    return [line for line in lines if line.strip() not in ("%",)]


def test_every_corpus_line_parses_the_same_both_ways():
    parser = Parser()
    lines = corpus_lines()
    assert len(lines) > 200
    for line in lines:
        same(line, parser)


def test_one_template_per_shape():
    parser = Parser()
    a = parser.block(1, "G1 Z650 X1=12.5 F2400")
    b = parser.block(2, "G1 Z7 X1=.5 F3")
    assert a.template is b.template
    assert a.numbers == (1.0, 650.0, 12.5, 2400.0) and b.numbers == (1.0, 7.0, 0.5, 3.0)
    assert b.column(a.template.body.words[3].col) == 13  # F in "G1 Z7 X1=.5 F3"


def test_shape_keeps_digits_that_are_not_numbers():
    shape = shape_of('#<r2> = [#1 * 2] (MSG, part 3) MATERIAL "6063-T5"')
    assert shape.numbers == ("1", "2")
    assert "<r2>" in shape.text and '"6063-T5"' in shape.text
    assert "()" in shape.text and shape.messages == (("part 3", 18, "MSG"),)  # comments are the line's, not the shape's


def test_lines_that_differ_only_in_comments_share_a_template():
    parser = Parser()
    a = parser.block(1, "G1 Z10 (first pass) F100 ; note 1")
    b = parser.block(2, "G1 Z20 (MSG, second pass, longer) F200 ; another note")
    assert a.template is b.template
    assert b.messages[0].text == "second pass, longer"
    assert b.column(b.messages[0].col) == 8
    assert b.column(b.template.body.words[2].col) == 35  # F, after the longer comment
    assert shape_of("X1=5 #2=3").numbers == ("5", "3")


_pieces = st.sampled_from(
    ["G", "M", "Z", "X1=", "X2=", "F", "P", "R", "#", "#<a b>", "#<_g>", "[", "]", "+", "-", "*", "/", "**", " MOD ",
     " EQ ", " AND ", "SIN[", "ATAN[", "O", "<n>", " if ", " sub ", " call ", "N", "/", "(x 1)", "(MSG, 2)", ";c 3",
     '"s 4"', "MATERIAL ", "SECTION ", "H=", "=", " ", "\t", ".", "$"]
)
_numbers = st.one_of(
    st.integers(0, 99999).map(str),
    st.floats(0, 1e4, allow_nan=False).map(lambda f: f"{f:.3f}"),
    st.sampled_from([".5", "2.", "0", "007", "1.2.3"]),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(st.one_of(_pieces, _numbers), min_size=1, max_size=14))
def test_random_lines_parse_the_same_both_ways(parts):
    same("".join(parts), Parser())


def test_the_number_pattern_lifts_what_its_plain_spelling_lifts():
    """lang/shape.py writes its number pattern with a first character of its own, for the regex engine's
    scan; on any text it splits as the plain spelling of a number token does."""
    import random
    import re

    from rbcnc.lang import shape

    digits = r"\d++(?:[ \t]*+\d++)*+"
    plain = re.compile(rf"({digits}(?:[ \t]*+\.(?:[ \t]*+\d++)*+)?+|\.[ \t]*+{digits})(?![ \t]*=)")
    rng = random.Random(12)
    alphabet = "0123456789. \t=X#[]+-\n"
    for _ in range(50_000):
        text = "".join(rng.choice(alphabet) for _ in range(rng.randrange(1, 16)))
        assert shape._PLAIN.split(text) == plain.split(text), text
    assert shape._PLAIN.split("G1 Z 1 2 . 5 X1=.5 #2 = 3") == plain.split("G1 Z 1 2 . 5 X1=.5 #2 = 3")


def test_text_with_no_blank_inside_a_number_splits_as_any_text_does():
    """lang/shape.split_numbers takes a tighter pattern for text with no blank between two of [0-9.]; on
    any text, with blanks inside numbers or not, it splits as the language's number pattern does."""
    import random

    from rbcnc.lang import shape

    rng = random.Random(13)
    tight = 0
    for blanks in ("  \t", " ", ""):
        alphabet = "0123456789.=X#[]+-\nGZ" + blanks
        for _ in range(30_000):
            text = "".join(rng.choice(alphabet) for _ in range(rng.randrange(1, 24)))
            assert shape.split_numbers(text) == shape._PLAIN.split(text), text
            tight += shape._BLANK_INSIDE.search(text) is None
    assert 20_000 < tight < 80_000  # both ways were taken
    assert shape._BLANK_INSIDE.search("G1 Z 1 2.5 X1=3") and not shape._BLANK_INSIDE.search("G1 Z12.5 X1 = 3 F 7")


def test_a_column_after_a_comment_is_the_lines_own_in_a_line_with_no_number():
    """The shape holds a comment as "()": a line with no number to lift is shorter in its shape too, and
    its columns must still map back (they did only where a number was lifted: E503 pointed into the note)."""
    from rbcnc.interp.compile import compile_source

    (diag,) = compile_source("(note) MATERIAL\n").diagnostics
    assert (diag.code, diag.column) == ("E503", 8)
    same("(x 1)MATERIAL ", Parser())
