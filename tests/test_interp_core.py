"""The interpreter core: plan, then commit; no error hides another (issue 10)."""

import json
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

from rbcnc.canon import trace
from rbcnc.interp.compile import compile_source

SETUP = 'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\n'


def diags(source: str):
    return [(d.code, d.line) for d in compile_source(source).diagnostics]


def ops(source: str):
    return [(op.kind, op.line, op.axes, op.feed) for op in compile_source(source).ops]


def test_a_rejected_block_changes_no_modal_state():
    # G20 in a rejected block must not put the following blocks in inches
    result = compile_source("M10\nG20 G0 Q5\nG0 Z10\n")
    assert [d.code for d in result.diagnostics] == ["E405"]
    assert result.ops[-1].axes == (("Z", 10.0),)
    # nor G91, F or the motion mode
    result = compile_source("M10\nG0 Z100\nG91 G1 Z5 F100 U1\nZ20\nG1 Z30\nG1 Z40\n")
    assert [(d.code, d.line) for d in result.diagnostics] == [("E405", 3), ("E409", 5)]
    assert result.ops[2] == result.ops[2]._replace(kind="rapid", axes=(("Z", 20.0),))  # G0 and G90 still in force
    assert "the F at line 3 was rejected" in result.diagnostics[1].message  # said once, not again at line 6
    result = compile_source("G1 Z5 F100 U1\nZ20\n")
    assert "the G0/G1 at line 1 was rejected" in result.diagnostics[1].message


def test_a_rejected_cycle_is_not_the_first_motion():
    # G72 R5 is out of reach: it moved nothing, so a setup statement may still follow it
    found = diags(SETUP + "G72 R5 L100\nTOLERANCE 0.5\n")
    assert [code for code, _ in found] == ["E510"]


def test_one_error_never_hides_the_safety_checks():
    # an unknown M3, then X1 past its travel, then Z moved unclamped: all three are found
    source = "G0 Z10\nM3\nG0 X1=100\n"
    assert diags(source) == [("E514", 1), ("E403", 2), ("E513", 3)]
    without = "G0 Z10\nG0 X1=100\n"
    assert diags(without) == [("E514", 1), ("E513", 2)]
    # a G1 with no feed, then an unclamped rapid
    assert diags("M10\nG1 Z10\nM11\nG0 Z20\n") == [("E409", 2), ("E514", 4)]


def test_a_follow_on_error_is_said_once_and_names_its_cause():
    source = 'MATERIAL "6063-T5"\nSECTION BOX H=40 B=30\nSTOCK LENGTH=1300\nG70\nG72 R1000 L100\nG72 R900 L100\n'
    result = compile_source(source)
    assert [(d.code, d.line) for d in result.diagnostics] == [("E507", 2), ("E504", 4)]
    assert "SECTION at line 2 was rejected" in result.diagnostics[1].message
    # a statement never written holds up every cycle: said once, at the first, with the program's own setup
    missing = compile_source('MATERIAL "6061-T6"\nSTOCK LENGTH=1300\nG70\nG72 R1000 L100\nG72 R900 L100\n')
    assert [(d.code, d.line) for d in missing.diagnostics] == [("E504", 3)]
    assert "every cycle after it needs it too" in missing.diagnostics[0].message
    assert 'MATERIAL "6061-T6"' in missing.diagnostics[0].hint and "STOCK LENGTH=" in missing.diagnostics[0].hint


def test_a_default_span_stops_where_an_evaluated_g71_e2_starts():
    literal = SETUP + "G70\nG0 Z60\nG72 R1000\nG71 E2 R1000 Q150\n"
    named = SETUP + "#<q> = 150\nG70\nG0 Z60\nG72 R1000\nG71 E2 R1000 Q#<q>\n"
    ends = [max(op.target("Z") or 0 for op in compile_source(s).ops if op.line == line) for s, line in
            ((literal, 6), (named, 7))]
    assert ends == [940.0, 940.0]
    # a G71 E2 the lookahead could not know (its Q set after the G72) is said, not silently wrong
    late = SETUP + "G70\nG0 Z60\nG72 R1000\n#<q> = 150\nG71 E2 R1000 Q#<q>\n"
    assert ("W504", 8) in diags(late)


def test_g0_p_alone_and_blanks_inside_numbers():
    assert ops("G0 P15\n") == [("rapid", 1, (("P", 15.0),), None)]
    assert ops("M10\nG1 Z 1 0 0 . 5 F 1 0 0\n")[-1] == ("feed", 2, (("Z", 100.5),), 100.0)
    assert ops("M10\nG1 Z100.5 F100\n") == ops("M10\nG1 Z 1 0 0 . 5 F 1 0 0\n")
    # P with G1 (in the block or in force) is still not an axis of G1
    assert diags("G1 P10 Z5 F100\n")[0] == ("E405", 1)
    assert diags("M10\nG1 Z5 F100\nP10\n")[-1] == ("E405", 3)


def test_setup_names_with_digits_parse_the_same_shaped_or_not():
    from rbcnc.lang.parser import Parser, parse_shape

    for line in ("MATERIAL G0", "SECTION Z1 H=4", "N10 SECTION T2 H=5"):
        exact = parse_shape(line, shaped=False)
        shaped = Parser().block(1, line)
        assert exact.body.head == shaped.template.body.head, line


def test_passes_are_capped_by_the_profile_and_long_cycles_are_warned_of():
    found = compile_source(SETUP + "G72 R1000 Q100000 L100\n").diagnostics
    assert [d.code for d in found] == ["E412"] and "allows (20)" in found[0].message
    # 20 passes over 1100 mm at 10 mm/min: about 37 h
    long = compile_source(SETUP + "G70\nG0 Z60\nF10\nG72 R1000 Q20 L1100\n").diagnostics
    assert [d.code for d in long if d.code == "W505"] == ["W505"]
    assert not [d for d in compile_source(SETUP + "G70\nG0 Z60\nG72 R1000 Q3 L900\n").diagnostics if d.code == "W505"]


def test_typos_get_a_human_answer():
    cases = {
        "SECTON Z H=40 B=20 T=2\n": "did you mean SECTION?",
        "G7O\n": "G70",
        "G0 X1=2,5\n": "2.5",
        "O<half> sub\nO<half> endsub\nO<hlaf> call\n": "did you mean O<half>?",
        "#<radius> = 5\nG0 Z#<raduis>\n": "did you mean #<radius>?",
        'MATERIAL "6036-T5"\n': "did you mean 6063-T5",
        "SECTION TUBEE D=40 T=2\n": "did you mean TUBE",
        "SECTION Z H=40 B=20 TT=2\n": "did you mean T=?",
        "O100 iff [1]\n": "did you mean if?",
        "G73\n": "did you mean G72",
    }
    for source, wanted in cases.items():
        (diag,) = compile_source(source).diagnostics
        assert wanted in diag.message + " " + (diag.hint or ""), (source, diag)


def test_compile_json_tells_m0_from_m1(tmp_path):
    path = tmp_path / "stops.rbp"
    path.write_text("M0\nM1\nM30\n")
    proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "compile", "--format", "json", str(path)],
                          capture_output=True, text=True, timeout=60)
    moves = json.loads(proc.stdout)["moves"]
    assert [(m["kind"], m["optional"], m["origin"]) for m in moves] == [
        ("stop", False, "M0"), ("stop", True, "M1"), ("end", False, "M30")]


# ---------------------------------------------------------------------- the property: a rejected block is invisible
GOOD = st.sampled_from([
    "G0 Z100", "G0 X1=5", "G1 Z200 F1000", "Z250", "G91", "G90", "G20", "G21", "F500", "G0 X2=3 U0",
    "G1 Z10 X1=2", "M10", "M10 P6", "G4 P1", "G0 P9", "#1 = [#1 + 1]", "G0 Z#1", "M0", "M1",
])
BAD = st.sampled_from([
    "G20 G0 Q5", "G91 G1 Z5 U3", "G21 F0", "G1 F100 M3", "G0 G1 Z1", "G90 G0 R5", "G20 M10 P-1",
    "G91 G4 P-1", "G0 X1=[1/0]", "G1 F200 Z[SQRT[-1]]", "G21 M10 G4", "F700 G0 E1", "G20 G1 F100 X1=5",
])


@settings(max_examples=200, deadline=None)
@given(st.lists(GOOD, max_size=12), BAD, st.lists(GOOD, max_size=12))
def test_a_rejected_block_leaves_the_canon_as_a_blank_line_would(before, bad, after):
    with_blank = "\n".join([*before, "", *after]) + "\n"
    with_bad = "\n".join([*before, bad, *after]) + "\n"
    clean, rejected = compile_source(with_blank), compile_source(with_bad)
    bad_line = len(before) + 1
    own = [d for d in rejected.diagnostics if d.line == bad_line]
    assert own and own[0].is_error, (bad, rejected.diagnostics)
    assert trace(rejected.ops) == trace(clean.ops)
    follow_ons = {d.key() for d in rejected.diagnostics if "was rejected" in d.message}
    others = {d.key() for d in rejected.diagnostics if d.line != bad_line and d.key() not in follow_ons}
    assert others <= {d.key() for d in clean.diagnostics}
