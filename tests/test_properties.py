"""Whatever a program says, checking it gives diagnostics, never an exception."""

import pathlib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rbcnc.interp.compile import compile_source
from rbcnc.interp.interpreter import Options

from .golden import BAD, OK

PROGRAMS = sorted((pathlib.Path(__file__).parent.parent / "programs").glob("*.rbp"))
CORPUS = [pathlib.Path(p).read_bytes() for p in OK + BAD + PROGRAMS]


@st.composite
def mutated(draw):
    data = bytearray(draw(st.sampled_from(CORPUS)))
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["flip", "insert", "delete", "duplicate", "swap"]))
        if not data:
            data = bytearray(b"G")
        at = draw(st.integers(0, len(data) - 1))
        if kind == "flip":
            data[at] = draw(st.sampled_from(b"[]()#<>=/%;\"GMOZX12.-+* \n\x00\xff"))
        elif kind == "insert":
            data[at:at] = draw(st.sampled_from([b"[", b"]", b"O1 if [1]\n", b"O1 endif\n", b"G1", b"#<x>", b"\n", b"9" * 30]))
        elif kind == "delete":
            del data[at : at + draw(st.integers(1, 10))]
        elif kind == "duplicate":
            line_start = data.rfind(b"\n", 0, at) + 1
            line_end = data.find(b"\n", at)
            data[line_start:line_start] = data[line_start : (line_end + 1 if line_end >= 0 else len(data))]
        else:
            other = draw(st.integers(0, len(data) - 1))
            data[at], data[other] = data[other], data[at]
    return bytes(data)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_programs_only_diagnose(data):
    result = compile_source(data, "mutant.rbp", Options(max_iterations=1000))
    assert not result.internal_error, result.diagnostics
    for diag in result.diagnostics:
        assert diag.line >= 1 and diag.column >= 1 and diag.message
