"""Version 1.2 of the language, the shop's words: radii on a face, chord and rise, values in DEBUG and
PRINT, and LinuxCNC's habits (#<_value>, EXISTS, computed calls, named titles, M98/M99).

The LinuxCNC cases are LinuxCNC's own interpreter tests (tests/interp in its repository), in the part
of the language rbcnc shares: their programs with the machine's axes for LinuxCNC's, and the messages
LinuxCNC's expected output gives, character for character."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from rbcnc.canon import printed
from rbcnc.interp.compile import compile_source

SETUP = 'MATERIAL "6063-T5"\nSECTION BOX H=40 B=20 T=2\nSTOCK LENGTH=1800\nG70\nG0 Z100\n'


def compiled(text: str):
    return compile_source(text, "<test>")


def errors(text: str) -> list[tuple[str, int, int]]:
    return [(d.code, d.line, d.column) for d in compiled(text).diagnostics if d.is_error]


def moves(text: str) -> list[tuple[str, tuple]]:
    result = compiled(text)
    assert not result.errors, result.diagnostics
    return [(op.kind, op.axes) for op in result.ops if op.kind != "message"]


def values(text: str) -> list[str]:
    result = compiled(text)
    assert not result.errors, result.diagnostics
    return [value["text"] for value in printed(result.ops)]


# ---------------------------------------------------------------------- radii on a face
def test_an_inner_radius_on_a_box_bends_what_the_centre_line_radius_bends():
    inner = moves(SETUP + "RADIUS INNER\nG72 R730 Q3 L400\nM30\n")
    centre = moves(SETUP + "G72 R750 Q3 L400\nM30\n")
    assert inner == centre


@pytest.mark.parametrize("kind, dims", [("RECT", "H=10 B=50"), ("Z", "H=40 B=20 T=2"), ("TEE", "H=40 B=30 T=4"),
                                        ("ANGLE", "H=40 B=40 T=4"), ("TUBE", "D=40 T=2"),
                                        ("CHANNEL", "H=40 B=20 T=3")])
def test_each_section_kind_moves_its_faces_by_its_own_neutral_axis(kind, dims):
    from rbcnc.forming.sections import parse_section

    section = parse_section(f"{kind} {dims}")
    head = f'MATERIAL "6063-T5"\nSECTION {kind} {dims}\nSTOCK LENGTH=1800\nG70\nG0 Z100\n'
    inner = section.from_neutral("INNER", 1500.0)
    outer = section.from_neutral("OUTER", 1500.0)
    assert inner == pytest.approx(1500.0 - section.centroid)
    assert outer == pytest.approx(1500.0 + section.depth - section.centroid)
    expected = moves(head + "G72 R1500 L300\nM30\n")
    assert _close(moves(head + f"RADIUS INNER\nG72 R{inner:.9f} L300\nM30\n"), expected)
    assert _close(moves(head + f"RADIUS OUTER\nG72 R{outer:.9f} L300\nM30\n"), expected)


def _close(got, expected) -> bool:
    return len(got) == len(expected) and all(
        a[0] == b[0] and [n for n, _ in a[1]] == [n for n, _ in b[1]]
        and all(math.isclose(x, y, abs_tol=1e-6) for (_, x), (_, y) in zip(a[1], b[1])) for a, b in zip(got, expected))


def test_radius_holds_until_the_next_radius_and_reaches_the_pre_bends():
    text = SETUP.replace("G70\nG0 Z100\n", "G70\n") + "RADIUS INNER\nG71 E1 R730\nRADIUS CENTRE\nG72 R750 L300\nM30\n"
    result = compiled(text)
    assert not result.errors, result.diagnostics
    pre, rolled = result.segments
    assert pre.target_radius == pytest.approx(750.0) and pre.figure.face == "INNER" and pre.figure.radius == 730
    assert rolled.target_radius == pytest.approx(750.0) and rolled.figure.face == "CENTRE"
    assert any("G71 E1 R730 inner" in (op.origin or "") for op in result.ops)


def test_an_outer_radius_that_leaves_no_neutral_axis_is_an_error_at_its_word():
    found = compiled(SETUP + "RADIUS OUTER\nG72 R15 L100\nM30\n")
    (error,) = [d for d in found.diagnostics if d.is_error]
    assert (error.code, error.line, error.column) == ("E412", 7, 5)
    assert "outer face" in error.message


@pytest.mark.parametrize("word, code", [("INSIDE", "E503"), ("INNR", "E503"), ("", "E503")])
def test_a_face_named_otherwise_is_said_with_the_word_to_write(word, code):
    found = compiled(f"RADIUS {word}\n")
    (error,) = [d for d in found.diagnostics if d.is_error]
    assert error.code == code and ("INNER" in error.message or "INNER" in (error.hint or ""))


def test_center_is_centre():
    assert moves(SETUP + "RADIUS CENTER\nG72 R750 L300\nM30\n") == moves(SETUP + "G72 R750 L300\nM30\n")


# ---------------------------------------------------------------------- chord and rise
def test_chord_and_rise_is_the_arc_of_their_radius_and_sweep():
    by_chord = moves(SETUP + "G72 C1200 H300\nM30\n")
    by_angle = moves(SETUP + "G72 R750 A106.2602047\nM30\n")
    assert _close(by_chord, by_angle)
    z_end = [dict(axes)["Z"] for kind, axes in by_chord if kind == "feed"][-1]
    assert z_end == pytest.approx(100 + 750 * 2 * math.asin(600 / 750), abs=1e-6)


def test_radius_and_chord_is_the_shorter_arc_and_a_rise_past_half_the_chord_the_longer():
    short = compiled(SETUP + "G72 R750 C1200\nM30\n").segments[0]
    assert short.end - short.start == pytest.approx(750 * 2 * math.asin(0.8))
    tall = compiled('MATERIAL "6063-T5"\nSECTION BOX H=40 B=20 T=2\nSTOCK LENGTH=3000\nG70\nG0 Z100\n'
                    "G72 C600 H450\nM30\n").segments[0]
    radius = (300 ** 2 + 450 ** 2) / 900
    assert tall.target_radius == pytest.approx(radius)
    assert tall.end - tall.start == pytest.approx(radius * (2 * math.pi - 2 * math.asin(300 / radius)))


def test_chord_and_rise_measure_on_the_face_radius_names():
    inner = compiled(SETUP + "RADIUS INNER\nG72 C1200 H300\nM30\n").segments[0]
    assert inner.target_radius == pytest.approx(770.0)  # R750 on the inner face: R770 at the centre line
    assert inner.figure.chord == 1200 and inner.figure.rise == 300 and inner.figure.face == "INNER"
    assert inner.end - inner.start == pytest.approx(770 * 2 * math.asin(600 / 750))


@pytest.mark.parametrize("words, code, col", [
    ("G72 R500 C1200", "E412", 10),   # the chord is longer than the diameter
    ("G72 H300", "E411", 5),          # a rise without its chord
    ("G72 C1200", "E411", 5),         # a chord without a radius or a rise
    ("G72 C1200 L300", "E415", 11),   # a chord and a length
    ("G72 R750 C1200 A20", "E415", 16),
    ("G72 R750 C1200 H300", "E415", 16),
    ("G72 C-5 H2", "E412", 5),
    ("G72 R0 C100", "E412", 5),
])
def test_chord_and_rise_slips_are_errors_at_their_word(words, code, col):
    assert errors(SETUP + words + "\nM30\n")[0] == (code, 6, col)


# ---------------------------------------------------------------------- values in messages
def test_debug_formats_values_as_linuxcnc_does():
    # LinuxCNC tests/interp/magic_comments/param_format_printing: its program and its expected messages
    program = """#<value> = 1.123456789
(DEBUG, native value = #<value>)
(DEBUG, Test round to integer: %d#<value>)
(DEBUG, Test round to 4 decimals: %f#<value>)
(DEBUG, Test format separate from param: %f The value is: #<value>)
(DEBUG, Test round to 7 decimals: %.7f#<value>)
#<value2> = 2.3456789
(DEBUG, native value2 = #<value2>)
(DEBUG, Test2 round all params in line to 4 decimals: %f The values are: #<value>,  #<value2>)
(DEBUG, Test2 only round last value to integer: The values are: #<value>,  %d#<value2>)
M2
"""
    assert [" ".join(text.split()) for text in values(program)] == [
        "native value = 1.123457", "Test round to integer: 1", "Test round to 4 decimals: 1.1235",
        "Test format separate from param: The value is: 1.1235", "Test round to 7 decimals: 1.1234568",
        "native value2 = 2.345679", "Test2 round all params in line to 4 decimals: The values are: 1.1235, 2.3457",
        "Test2 only round last value to integer: The values are: 1.123457, 2"]
    assert values("#<v> = 2\n(DEBUG,  kept as written: #<v>)\n") == ["  kept as written: 2.000000"]


def test_debug_says_what_is_not_set_and_runs_once_each_time_its_block_runs():
    text = "#1 = -0.0000001\n(print,#1 #<nope> #0 #5001 #<_value> ##1 # x)\nO1 repeat [3]\n#2 = [#2 + 1]\n" \
           "(DEBUG, pass #2)\nO1 endrepeat\n(MSG, #2 stays as it is)\n"
    result = compiled(text)
    shown = printed(result.ops)
    assert [v["text"] for v in shown] == ["0.000000 ###### ###### ###### 0.000000 #0.000000 # x",
                                          " pass 1.000000", " pass 2.000000", " pass 3.000000"]
    assert [v["kind"] for v in shown] == ["PRINT", "DEBUG", "DEBUG", "DEBUG"]
    assert [v["line"] for v in shown] == [2, 5, 5, 5]
    assert [op.message for op in result.ops if op.kind == "message" and op.origin is None] == ["#2 stays as it is"]


def test_check_prints_the_values_in_text_and_json(tmp_path):
    program = tmp_path / "arch.rbp"
    program.write_text("#<c> = 1200\n#<h> = 300\n(DEBUG, R = #<r>)\n#<r> = [[#<c> * #<c> / 4 + #<h> * #<h>] / "
                       "[2 * #<h>]]\n(DEBUG, R = #<r>)\n(PRINT, %.1f#<r>)\n", encoding="utf-8")
    text = subprocess.run([sys.executable, "-m", "rbcnc", "check", str(program)], capture_output=True, text=True)
    assert text.returncode == 0, text.stderr
    lines = [line for line in text.stdout.splitlines() if "DEBUG" in line or "PRINT" in line]
    assert lines == [f"{program}:3: DEBUG  R = ######", f"{program}:5: DEBUG  R = 750.000000",
                     f"{program}:6: PRINT  750.0"]
    found = subprocess.run([sys.executable, "-m", "rbcnc", "check", "--format", "json", str(program)],
                           capture_output=True, text=True)
    document = json.loads(found.stdout)
    assert document["files"][0]["values"] == [
        {"line": 3, "column": 1, "kind": "DEBUG", "text": " R = ######"},
        {"line": 5, "column": 1, "kind": "DEBUG", "text": " R = 750.000000"},
        {"line": 6, "column": 1, "kind": "PRINT", "text": " 750.0"}]


# ---------------------------------------------------------------------- LinuxCNC's habits
def test_value_reads_zero_before_any_call_and_is_set_by_return_and_endsub():
    # LinuxCNC tests/interp/return-value, its messages
    program = """(debug,_value: - expected 0, got #<_value>)
o1000 sub
o1010 if [#1 GT 0]
o1010    return [123*[#1]]
o1010 endif
o1020 if [#1 LT 0]
o1020    return
o1020 endif
o1000 endsub [4712]
#<arg> = 2
o1000 call [#<arg>]
(debug,call with arg1=#<arg> got #<_value>)
#<arg> = -1
o1000 call [#<arg>]
(debug,call with arg1=#<arg> got #<_value>)
#<arg> = 0
o1000 call [#<arg>]
(debug,call with arg1=#<arg> got #<_value>)
m2
"""
    assert values(program) == ["_value: - expected 0, got 0.000000", "call with arg1=2.000000 got 246.000000",
                               "call with arg1=-1.000000 got 0.000000", "call with arg1=0.000000 got 4712.000000"]


def test_the_line_and_a_parameter_numbered_by_a_function_as_linuxcnc_gives_them():
    # LinuxCNC tests/interp/return-value (its first message, line 6) and namedparam-bug424
    program = "; test that #<_value> is accessible and is 0\n\n;\n;\n#<expect> = 0\n" \
              "(debug,line #<_line>: _value: - expected #<expect>, got #<_value>)\n#<a>=2\n#atan[1]/[1]=3\n#3=4\n" \
              "G0 X1=#<a> X2=#45\n(DEBUG, #3 #<_line>)\n"
    assert values(program) == ["line 6.000000: _value: - expected 0.000000, got 0.000000", " 4.000000 11.000000"]
    assert [dict(axes) for kind, axes in moves(program)] == [{"X1": 2.0, "X2": 3.0}]
    assert errors("#<_line> = 5\n")[0][0] == "E304"


def test_exists_as_linuxcnc_answers_it():
    # LinuxCNC tests/interp/exists: X EXISTS[#1] Y EXISTS[#99999] Z EXISTS[#<a>] A EXISTS[#<b>] gives 1 0 1 0
    program = "#<a>=999\n(DEBUG, %d#<q>)\n#1 = EXISTS[#1]\n#2 = EXISTS[#99999]\n#3 = EXISTS[#<a>]\n" \
              "#4 = EXISTS[#<b>]\n(DEBUG, %d#1 #2 #3 #4)\n#11=2\n#12=99999\n#5 = EXISTS[##11]\n#6 = EXISTS[##12]\n" \
              "(DEBUG, %d#5 #6)\n#<_g> = 1\nO<s> sub\n#31 = EXISTS[#<a>]\n#32 = EXISTS[#<_g>]\nO<s> endsub\n" \
              "O<s> call\n(DEBUG, %d#31 #32)\n"  # (#1 … #30 are a call's own: #31 on keeps what the call set)
    assert [text.strip() for text in values(program)] == ["######", "1 0 1 0", "1 0", "0 1"]
    assert errors("G0 X1=[EXISTS[1]]\n")[0][0] == "E303"
    assert errors("#2=99999\nG0 X1=[EXISTS[###2]]\n")[0][0] == "E305"  # the inner read is a read


def test_computed_calls():
    # LinuxCNC tests/interp/m98m99/14-o-expression-call and oword-bug315-p2
    program = """#2 = 10
O[#2 * 10] call
M98 P[5 * 5 * 2 * 2 + 100]
o<multipass> sub
#<sub> = 2
o#<sub> call
o<multipass> endsub
o<multipass> call
M30
O100 sub ; rs274ngc subroutine
(print,In sub 100)
O100 endsub
o1 sub
(debug,not executing this one)
o1 endsub
o2 sub
(debug,executing this one)
o2 endsub
O200     ; numbered subprogram
(print,In sub 200)
M99
"""
    assert values(program) == ["In sub 100", "In sub 200", "executing this one"]
    assert errors("#1 = 2.5\nO#1 call\n") == [("E210", 2, 1)]
    assert errors("O[7] call\n")[0][0] == "E206"
    assert errors("O[1] if [1]\nO[1] endif\n")[0][0] == "E210"


def test_a_named_title_and_a_title_after_the_subroutines():
    # LinuxCNC tests/interp/m98m99/13-named-program and 11-main-program-oword (legal, ended by %)
    named = compiled("%\n(test-named.ngc:  Test named programs)\nO<MyProgram>\n(...program body)\nM30\n%\n")
    assert not named.diagnostics and named.program.name == "O<myprogram>"
    after = compiled("O2 sub (subprogram begin)\n(in sub 2)\nG0 X1=3\nO2 endsub\n\nO1 (main program begin)\n"
                     "G0 X2=2\nO2 call\n")
    assert not after.diagnostics, after.diagnostics
    assert after.program.name == "O1"
    assert [dict(axes) for kind, axes in [(op.kind, op.axes) for op in after.ops]] == [{"X2": 2.0}, {"X1": 3.0}]
    assert errors("G0 X1=1\nO<late>\n") == [("E209", 2, 1)]


def test_m98_runs_subprograms_as_linuxcnc_does():
    # LinuxCNC tests/interp/m98m99/02-variables: #1 … #30 are the caller's in a subprogram, a call's own in an O-sub
    program = """#1 = 42.01
#30 = 42.30
#31 = 42.31
(PRINT,Q MAIN/FANUC:  PRE-M98:  1=#1; 30=#30; 31=#31)
M98 P1
(PRINT,Q MAIN/FANUC:  POST-M98:  1=#1; 30=#30; 31=#31)
#1 = 42.01
#30 = 42.30
#31 = 42.31
(PRINT,Q MAIN/RS274NGC:  PRE-O-CALL:  1=#1; 30=#30; 31=#31)
O2 call
(PRINT,Q MAIN/RS274NGC:  POST-O-CALL:  1=#1; 30=#30; 31=#31)
M30

O1  ; Fanuc-style
(PRINT,Q O1:  START:  1=#1; 30=#30; 31=#31)
#1 = 13.01
#30 = 13.30
#31 = 13.31
(PRINT,Q O1:  END:  1=#1; 30=#30; 31=#31)
M99

O2 sub  ; rs274ngc-style
(PRINT,Q O2:  START:  1=#1; 30=#30; 31=#31)
#1 = 13.01
#30 = 13.30
#31 = 13.31
(PRINT,Q O2:  END:  1=#1; 30=#30; 31=#31)
O2 endsub
"""
    shown = [" ".join(text.split()[1:]) for text in values(program)]  # LinuxCNC's test drops the first word
    assert shown == ["MAIN/FANUC: PRE-M98: 1=42.010000; 30=42.300000; 31=42.310000",
                     "O1: START: 1=42.010000; 30=42.300000; 31=42.310000",
                     "O1: END: 1=13.010000; 30=13.300000; 31=13.310000",
                     "MAIN/FANUC: POST-M98: 1=13.010000; 30=13.300000; 31=13.310000",
                     "MAIN/RS274NGC: PRE-O-CALL: 1=42.010000; 30=42.300000; 31=42.310000",
                     "O2: START: 1=0.000000; 30=0.000000; 31=42.310000",
                     "O2: END: 1=13.010000; 30=13.300000; 31=13.310000",
                     "MAIN/RS274NGC: POST-O-CALL: 1=42.010000; 30=42.300000; 31=13.310000"]


def test_m98_loops_and_nests():
    # LinuxCNC tests/interp/m98m99/05-M98-loops and 07-nested-subs
    loops = "#1 = 0\nM98 P1 L10\n(PRINT,X MAIN 10LOOP PARAM1 = #1)\n#1 = 0\nM98 P1 L0\n" \
            "(PRINT,X MAIN 0LOOP PARAM1 = #1)\n#1 = 0\nM98 P1 L2\n(PRINT,X MAIN 2LOOP PARAM1 = #1)\nM30\n\nO1\n" \
            "#1 = [#1 + 1]\n(PRINT,X SUB O1 PARAM1 = #1)\nM99\n"
    shown = [" ".join(text.split()[1:]) for text in values(loops)]
    assert shown == [f"SUB O1 PARAM1 = {k}.000000" for k in range(1, 11)] + ["MAIN 10LOOP PARAM1 = 10.000000",
                                                                             "MAIN 0LOOP PARAM1 = 0.000000",
                                                                             "SUB O1 PARAM1 = 1.000000",
                                                                             "SUB O1 PARAM1 = 2.000000",
                                                                             "MAIN 2LOOP PARAM1 = 2.000000"]
    nested = "#1 = 0\n(PRINT,X MAIN BEGIN:  1=#1)\nM98 P2 L5\n(PRINT,X MAIN END:  1=#1)\nM30\n\nO2\nM98 P1 L5\n" \
             "#1 = [FIX[#1] + 1]\n(PRINT,X O2 END:  1=#1)\nM99\n\nO1\n#1 = [#1 + 0.1]\n" \
             "(PRINT,X >>>> LOOP [O2.O1]:  #1)\nM99\n"
    shown = [" ".join(text.split()[1:]) for text in values(nested)]
    expected = ["MAIN BEGIN: 1=0.000000"]
    for outer in range(5):
        expected += [f">>>> LOOP [O2.O1]: {outer + inner / 10:.6f}" for inner in range(1, 6)]
        expected.append(f"O2 END: 1={outer + 1}.000000")
    assert shown == expected + ["MAIN END: 1=5.000000"]


def test_subprogram_slips():
    assert errors("G0 X1=1\nM99\n") == [("E212", 2, 1)]
    assert errors("M98 P7\nM30\nO1\nM99\n")[0][:2] == ("E206", 1)
    assert errors("M98 P2\nM30\nO2 sub\nO2 endsub\n")[0][0] == "E213"
    assert errors("O1 call\nM30\nO1\nM99\n")[0][0] == "E213"
    assert errors("M98\n")[0][0] == "E411"
    assert errors("M30\nO1\nG0 X1=1\n")[0] == ("E201", 2, 1)  # a subprogram with no M99
    assert errors("M98 P1 L-1\nM30\nO1\nM99\n")[0][0] == "E412"


def test_a_subprogram_that_calls_itself_for_ever_is_stopped():
    found = errors("M98 P1\nM30\nO1\nM98 P1\nM99\n")
    assert found and found[0][0] == "E307"


# ---------------------------------------------------------------------- messages that lead
def _slip_rows():
    import pathlib
    import re

    text = (pathlib.Path(__file__).parent.parent / "docs" / "diagnostics.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([^`]+)` \| (E\d{3}) \| ([^|]+) \|$", text, re.M)
    assert len(rows) >= 15
    return rows


@pytest.mark.parametrize("wrote, code, hint", _slip_rows())
def test_each_slip_in_the_docs_gets_its_hint(wrote, code, hint):
    text = wrote if not wrote.startswith("G72") else SETUP + wrote + "\n"
    found = [d for d in compiled(text + "\n").diagnostics if d.is_error]
    assert found, wrote
    first = found[0]
    assert first.code == code
    assert hint.strip() in f"{first.message} {first.hint or ''}"


def test_an_error_that_follows_from_another_is_said_once_naming_it():
    rejected_clamp = compiled('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nG70 P-5\n'
                              "G72 R1000 L300\nG72 R1000 L300\nM30\n")
    found = [(d.code, d.line) for d in rejected_clamp.diagnostics if d.is_error]
    assert found == [("E412", 4), ("E514", 5)]
    follow = [d for d in rejected_clamp.diagnostics if d.code == "E514"][0]
    assert "line 4 was rejected" in follow.message and "follows" in follow.hint
    broken = compiled("#<r> = [1000 + \nG0 X1=[#<r>]\nG0 X2=[#<r>]\n")
    found = [(d.code, d.line) for d in broken.diagnostics if d.is_error]
    assert found == [("E110", 1), ("E304", 2)]
    assert "line 1 was rejected" in broken.diagnostics[1].message
    # a parameter never set anywhere is still its own error, at each place
    alone = compiled("G0 X1=[#<r>]\nG0 X2=[#<q>]\n")
    assert [(d.code, d.line) for d in alone.diagnostics] == [("E304", 1), ("E304", 2)]


def test_verify_says_the_face_and_judges_chord_and_rise(tmp_path):
    program = tmp_path / "arch.rbp"
    program.write_text(SETUP.replace("STOCK LENGTH=1800", "STOCK LENGTH=1700") + "RADIUS INNER\nG72 C1200 H300 Q2\n"
                       "M11\nG28\nM30\n", encoding="utf-8")
    found = subprocess.run([sys.executable, "-m", "rbcnc", "verify", "--json", "--physics", "prior", str(program)],
                           capture_output=True, text=True)
    (segment,) = json.loads(found.stdout)["segments"]
    assert segment["face"] == "inner" and segment["face_target_radius"] == 750 and segment["target_radius"] == 770
    assert segment["face_radius"] == pytest.approx(segment["radius"] - 20)
    assert (segment["target_chord"], segment["target_rise"]) == (1200, 300)
    scale = segment["face_radius"] / segment["radius"]
    assert segment["face_chord"] == pytest.approx(segment["chord"] * scale)
    assert segment["rise_error_pct"] == pytest.approx(100 * (segment["face_rise"] - 300) / 300)
    assert segment["error_pct"] == pytest.approx(100 * (segment["face_radius"] - 750) / 750)
    within = all(abs(segment[key]) <= 1.0 for key in ("error_pct", "chord_error_pct", "rise_error_pct"))
    assert segment["ok"] == within
    assert found.returncode == (0 if within else 1)
    text = subprocess.run([sys.executable, "-m", "rbcnc", "verify", "--physics", "prior", str(program)],
                          capture_output=True, text=True, env={**__import__("os").environ, "COLUMNS": "200"}).stdout
    assert "750.0 inner" in text and "of 1 200.0" in text and "of 300.0" in text


def test_import_of_an_inner_contour_writes_radius_inner_and_verify_reads_the_drawing_so(tmp_path):
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new(units=4)  # millimetres
    msp = doc.modelspace()
    msp.add_line((0, 0), (200, 0))
    msp.add_arc((200, 1000), 1000, 270, 315)  # R1000, 45°, on from the line
    drawing = tmp_path / "arc.dxf"
    doc.saveas(drawing)
    program = tmp_path / "arc.rbp"
    made = subprocess.run([sys.executable, "-m", "rbcnc", "import", str(drawing), "--material", "6063-T5",
                           "--section", "Z H=40 B=20 T=2", "--contour", "inner", "-o", str(program)],
                          capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    text = program.read_text(encoding="utf-8")
    assert "RADIUS INNER" in text and "R1000 " in text
    compared = subprocess.run([sys.executable, "-m", "rbcnc", "verify", str(program), "--against", str(drawing),
                               "--json", "--physics", "prior"], capture_output=True, text=True)
    found = json.loads(compared.stdout)
    shifted = subprocess.run([sys.executable, "-m", "rbcnc", "verify", str(program), "--against", str(drawing),
                              "--json", "--physics", "prior", "--contour", "centre"], capture_output=True, text=True)
    assert found["max_deviation_mm"] < json.loads(shifted.stdout)["max_deviation_mm"]  # read as the inner face


def test_a_radius_measured_on_the_face_the_program_names_is_recorded_at_the_centre_line(tmp_path):
    import yaml

    program = tmp_path / "inner.rbp"
    program.write_text(SETUP + "RADIUS INNER\nG72 R730 L400\nM11\nG28\nM30\n", encoding="utf-8")
    curves = tmp_path / "curves"
    ran = subprocess.run([sys.executable, "-m", "rbcnc", "run", str(program), "--curves", str(curves), "--json"],
                         capture_output=True, text=True)
    assert ran.returncode in (0, 1), ran.stderr
    done = subprocess.run([sys.executable, "-m", "rbcnc", "record", str(program), "--radius", "736", "--line", "7",
                           "--curves", str(curves)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    (curve,) = curves.glob("*.yaml")
    trials = yaml.safe_load(curve.read_text(encoding="utf-8"))["trials"]
    assert [trial["R"] for trial in trials] == [pytest.approx(756.0)]  # the BOX's neutral axis: 20 mm outside
    assert "R 756.00 mm at the centre line (R 736 measured on the inner face)" in done.stdout


def test_a_first_verify_with_no_curve_says_the_machine_is_not_yet_measured(tmp_path):
    program = tmp_path / "first.rbp"
    program.write_text(SETUP + "G72 R900 Q2 L400\nM11\nG28\nM30\n", encoding="utf-8")
    found = subprocess.run([sys.executable, "-m", "rbcnc", "verify", str(program)], capture_output=True, text=True,
                           env={**__import__("os").environ, "COLUMNS": "250"})
    if found.returncode == 0:
        pytest.skip("the prior happened to be within TOLERANCE on this plant")
    assert found.returncode == 1  # CI reads it as not within TOLERANCE
    text = " ".join(found.stdout.split())
    assert "NOT YET MEASURED" in text and "FAIL" not in text
    assert "the machine is not yet measured" in text and f"rbcnc record {program} --radius R --line N" in text
