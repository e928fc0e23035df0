"""The CLI through a real subprocess, as CI pipelines run it."""

import json
import subprocess
import sys
from xml.etree import ElementTree

import pytest

from .golden import HERE

OK = HERE / "ok" / "motion.rbp"
WARN = HERE / "ok" / "setup.rbp"
BAD = HERE / "bad" / "unknown_gcode.rbp"
SUB = HERE / "bad" / "error_in_sub.rbp"


def rbcnc(*args):
    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_check_ok_exits_0():
    proc = rbcnc("check", OK)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "no problems" in proc.stdout


def test_check_error_exits_1_with_file_line_column_and_caret():
    proc = rbcnc("check", BAD)
    assert proc.returncode == 1
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(f"{BAD}:2:1: error E403:")
    assert lines[1].strip().endswith("G5 Z1")
    assert lines[2].rstrip().endswith("^")
    assert "\x1b[" not in proc.stdout  # no colour when not on a terminal


def test_warnings_pass_unless_strict():
    assert rbcnc("check", WARN).returncode == 0
    assert rbcnc("check", "--strict", WARN).returncode == 1


def test_usage_errors_exit_2(tmp_path):
    assert rbcnc("check", tmp_path / "missing.rbp").returncode == 2
    assert rbcnc("check", "--format", "yaml", OK).returncode == 2
    assert rbcnc("check", "--max-iterations", "0", OK).returncode == 2
    assert rbcnc("check").returncode == 2


def test_json_report():
    proc = rbcnc("check", "--format", "json", OK, SUB)
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    assert report["errors"] == 1 and report["warnings"] == 0
    assert [f["path"] for f in report["files"]] == [str(OK), str(SUB)]
    (diag,) = report["files"][1]["diagnostics"]
    assert set(diag) == {"severity", "code", "line", "column", "message", "hint", "call_chain"}
    assert (diag["severity"], diag["code"], diag["line"], diag["column"]) == ("error", "E301", 3, 9)
    assert diag["call_chain"] == [{"sub": "s", "line": 5, "column": 1}]


def test_junit_report_is_valid_xml_with_a_failure_per_error():
    proc = rbcnc("check", "--format", "junit", OK, BAD, WARN)
    root = ElementTree.fromstring(proc.stdout.split("\n", 1)[1])
    cases = root.findall("./testsuite/testcase")
    assert [c.get("name") for c in cases] == [str(OK), str(BAD), str(WARN)]
    assert [len(c.findall("failure")) for c in cases] == [0, 1, 0]
    assert cases[1].find("failure").get("type") == "E403"
    assert root.get("failures") == "1"


def test_github_annotations():
    proc = rbcnc("check", "--format", "github", BAD, WARN)
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(f"::error file={BAD},line=2,col=1,title=E403::G5 is not a code")
    assert any(line.startswith("::warning ") and "title=W502" in line for line in lines)


def test_block_delete_flag(tmp_path):
    program = tmp_path / "bd.rbp"
    program.write_text("M10\nG0 Z1\n/G0 Z2\n")
    assert "Z=2.000" in rbcnc("compile", program).stdout
    assert "Z=2.000" not in rbcnc("compile", "--block-delete", program).stdout


def test_max_iterations_flag(tmp_path):
    program = tmp_path / "loop.rbp"
    program.write_text("#1 = 0\nO1 while [#1 LT 50]\n#1 = [#1 + 1]\nO1 endwhile\n")
    assert rbcnc("check", program).returncode == 0
    proc = rbcnc("check", "--format", "json", "--max-iterations", "10", program)
    assert proc.returncode == 1
    assert json.loads(proc.stdout)["files"][0]["diagnostics"][0]["code"] == "E308"


def test_compile_text_is_the_trace():
    proc = rbcnc("compile", OK)
    assert proc.returncode == 0
    expected = (HERE / "ok" / "motion.canon").read_text()
    assert proc.stdout == expected


def test_compile_json():
    proc = rbcnc("compile", "--format", "json", OK)
    moves = json.loads(proc.stdout)["moves"]
    feed = next(m for m in moves if m["kind"] == "feed")
    assert feed == {"kind": "feed", "line": 7, "column": 5, "seq": 40, "axes": {"Z": 200.0, "X1": 10.0}, "feed": 2400.0,
                    "seconds": None, "message": None, "optional": False, "origin": "G1", "adjust": None,
                    "blend": False, "aim": None}
    assert moves[-1]["kind"] == "end"
    # docs/canon.md lists exactly these keys
    import re

    documented = re.findall(r"^\| `(\w+)` \|", (HERE.parent.parent / "docs" / "canon.md").read_text(), re.M)
    assert documented == list(feed)


def test_compile_with_errors_exits_1_and_prints_no_canon():
    proc = rbcnc("compile", BAD)
    assert proc.returncode == 1 and proc.stdout == "" and "E403" in proc.stderr


@pytest.mark.parametrize("program", sorted((HERE.parent.parent / "programs").glob("*.rbp")), ids=lambda p: p.name)
def test_example_programs_check_clean(program):
    proc = rbcnc("check", program)
    assert proc.returncode == 0, proc.stdout


def test_text_prints_200_diagnostics_per_file_then_counts_the_rest(tmp_path):
    path = tmp_path / "many.rbp"
    path.write_text("N10 G4 P0\n" * 500 + "G5\n")
    proc = rbcnc("check", path)
    assert proc.returncode == 1
    assert proc.stdout.count(": warning W101:") + proc.stdout.count(": error E403:") == 200
    assert "300 more not shown (E403 ×1, W101 ×299); --max-diagnostics 0 shows them all" in proc.stdout
    every = rbcnc("check", "--max-diagnostics", "0", path)
    assert every.stdout.count(": warning W101:") == 499 and "more not shown" not in every.stdout
    assert len(json.loads(rbcnc("check", "--format", "json", path).stdout)["files"][0]["diagnostics"]) == 500


def test_strict_summary_says_it_fails_and_control_characters_never_reach_the_terminal(tmp_path):
    path = tmp_path / "warn.rbp"
    path.write_text("N1 G4 P0\nN1 G4 P0 (\x1b]0;pwned\x07)\n")
    proc = rbcnc("check", "--strict", path)
    assert proc.returncode == 1 and "failing under --strict" in proc.stdout and "no errors" in proc.stdout
    assert "\x1b" not in proc.stdout and "\x07" not in proc.stdout
