"""rbcnc fmt: one canonical layout that never changes what a program means (issue 13)."""

import os
import pathlib
import stat
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rbcnc.canon import trace
from rbcnc.editor.fmt import format_text
from rbcnc.interp.compile import compile_source

from .golden import BAD, OK

ROOT = pathlib.Path(__file__).parent.parent
PROGRAMS = sorted((ROOT / "programs").glob("*.rbp")) + list(OK) + list(BAD)


def meaning(text: str, path: str):
    result = compile_source(text, path)
    # the diagnostics on each line (their order within a line follows the columns, which formatting moves)
    return trace(result.ops), sorted((d.line, d.code) for d in result.diagnostics)


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_formatting_keeps_the_canon_and_is_idempotent(path):
    text = path.read_text(encoding="utf-8")
    formatted = format_text(text)
    assert meaning(formatted, str(path)) == meaning(text, str(path))
    assert format_text(formatted) == formatted
    assert formatted.count("\n") == text.count("\n")  # lines stay where they are


def test_the_layout():
    source = (
        "n10 g1 f2400 x1=[#1*2] z650 g90  ; feed\n"
        "o<Arc> sub\n"
        "z 1 0 0 . 5\n"
        "o100 if [#<Radius> gt 2]\n"
        "#<radius>=[1+2*3]\n"
        "o100 endif\n"
        "O<arc> endsub\n"
        'material "6063-T5" yield=150\n'
        "G0 Z10 (first)\n"
        "G0 Z200 (second, longer)\n"
    )
    assert format_text(source) == (
        "N10 G90 G1 Z650 X1=[#1 * 2] F2400  ; feed\n"
        "O<Arc> sub\n"
        "  Z100.5\n"
        "  O100 if [#<Radius> GT 2]\n"
        "    #<Radius> = [1 + 2 * 3]\n"
        "  O100 endif\n"
        "O<Arc> endsub\n"
        'MATERIAL "6063-T5" YIELD=150\n'
        "G0 Z10   (first)\n"
        "G0 Z200  (second, longer)\n"
    )
    assert format_text("G1 Z[[1+2]*3] X1=-[2-1]\n") == "G1 Z[[1 + 2] * 3] X1=-[2 - 1]\n"
    assert format_text("G1 (in between) Z10\n") == "G1 (in between) Z10\n"  # a comment between words: kept


LETTERS = st.sampled_from(["G0", "G1", "g1", "G90", "G91", "G20", "G21", "M10", "M11", "G4"])
VALUES = st.sampled_from(["10", "2.5", ".5", "#1", "#<r>", "[#1 + 2]", "[2*3-1]", "-5", "[#<r>/2]", "1 0"])
AXES = st.sampled_from(["Z", "X1=", "X2=", "U", "F", "P"])


@st.composite
def blocks(draw):
    kind = draw(st.sampled_from(["words", "assign", "comment", "words"]))
    if kind == "assign":
        return f"{draw(st.sampled_from(['#1', '#<r>', '#<R>', '#2']))}={draw(VALUES)}"
    if kind == "comment":
        return draw(st.sampled_from(["(note)", "; note", "(MSG, hello)"]))
    words = [draw(LETTERS)] + [f"{draw(AXES)}{draw(VALUES)}" for _ in range(draw(st.integers(0, 3)))]
    draw(st.randoms()).shuffle(words)
    spaced = draw(st.sampled_from([" ", "  ", "", "\t"])).join(words)
    return spaced + draw(st.sampled_from(["", " (c)", "  ; end"]))


@settings(max_examples=200, deadline=None)
@given(st.lists(blocks(), min_size=1, max_size=15))
def test_generated_programs_mean_the_same_once_formatted(lines):
    text = "#1 = 3\n#<r> = 400\nM10 P8\n" + "\n".join(lines) + "\n"
    formatted = format_text(text)
    assert meaning(formatted, "gen.rbp") == meaning(text, "gen.rbp")
    assert format_text(formatted) == formatted


def rbcnc(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=60, cwd=cwd)


def test_check_diff_and_rewrite(tmp_path):
    messy = tmp_path / "messy.rbp"
    messy.write_text("g0 z10\nm30\n")
    os.chmod(messy, 0o640)
    tidy = tmp_path / "tidy.rbp"
    tidy.write_text("G0 Z10\nM30\n")
    check = rbcnc("fmt", "--check", messy, tidy)
    assert check.returncode == 1 and f"would reformat {messy}" in check.stderr and str(tidy) not in check.stderr
    diff = rbcnc("fmt", "--diff", messy)
    assert diff.returncode == 1 and "-g0 z10" in diff.stdout and "+G0 Z10" in diff.stdout
    assert messy.read_text() == "g0 z10\nm30\n"  # --check and --diff change nothing
    assert rbcnc("fmt", messy).returncode == 0
    assert messy.read_text() == "G0 Z10\nM30\n" and stat.S_IMODE(os.stat(messy).st_mode) == 0o640
    assert rbcnc("fmt", "--check", messy, tidy).returncode == 0
    binary = tmp_path / "bin.rbp"
    binary.write_bytes(b"\xff\xfe G0")
    kept = rbcnc("fmt", binary)
    assert kept.returncode == 0 and "left alone" in kept.stderr and binary.read_bytes() == b"\xff\xfe G0"


def test_the_repository_programs_are_formatted():
    assert rbcnc("fmt", "--check", *sorted((ROOT / "programs").glob("*.rbp"))).returncode == 0
