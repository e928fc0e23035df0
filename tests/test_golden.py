import pytest

from rbcnc.interp.compile import compile_file

from .golden import BAD, OK, expectation, options_for, render


@pytest.mark.parametrize("program", OK, ids=lambda p: p.stem)
def test_ok_program_gives_its_canon(program):
    expected = program.with_suffix(".canon").read_text(encoding="utf-8")
    assert render(program) == expected


@pytest.mark.parametrize("program", OK, ids=lambda p: p.stem)
def test_ok_program_has_no_errors(program):
    assert compile_file(str(program), options_for(program)).errors == 0


@pytest.mark.parametrize("program", BAD, ids=lambda p: p.stem)
def test_bad_program_gives_its_first_error(program):
    code, line, col = expectation(program)
    errors = [d for d in compile_file(str(program)).diagnostics if d.is_error]
    assert errors, f"{program.name} gave no error"
    first = errors[0]
    assert (first.code, first.line, first.column) == (code, line, col), first


def test_corpus_covers_every_error_code():
    from rbcnc.lang.diagnostics import CODES

    covered = {expectation(p)[0] for p in BAD}
    # produced by the file-level tests in test_bad_input.py instead of a corpus file
    generated = {"E100", "E101", "E102", "E103", "E104", "E120", "E310", "E900"}
    errors = {code for code, (severity, _) in CODES.items() if severity == "error"}
    assert errors - covered - generated == set()


def test_error_inside_a_subroutine_names_the_call_chain():
    program = next(p for p in BAD if p.stem == "error_in_sub")
    (diag,) = [d for d in compile_file(str(program)).diagnostics if d.is_error]
    assert [(site.sub, site.line) for site in diag.call_chain] == [("s", 5)]


def test_every_code_is_documented():
    import pathlib

    from rbcnc.lang.diagnostics import CODES

    doc = (pathlib.Path(__file__).parent.parent / "docs" / "diagnostics.md").read_text()
    for code, (severity, title) in CODES.items():
        assert f"| `{code}` | {severity} | {title} |" in doc
