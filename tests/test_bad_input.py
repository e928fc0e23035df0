"""Hostile files: each gets a clear diagnostic and exit 1, and nothing hangs.

Run through the real CLI; the timeout is a hang guard, not a speed target
(speed is measured in bench/)."""

import json
import subprocess
import sys

import pytest


def check(path, *extra):
    proc = subprocess.run(
        [sys.executable, "-m", "rbcnc.cli", "check", "--format", "json", *extra, str(path)],
        capture_output=True,
        timeout=120,
    )
    assert b"Traceback" not in proc.stderr, proc.stderr.decode()
    return proc.returncode, json.loads(proc.stdout)


def codes(report):
    return [d["code"] for f in report["files"] for d in f["diagnostics"]]


@pytest.mark.parametrize(
    "name, data, code",
    [
        ("latin1.rbp", "G0 Z1\nG0 Z2 (Größe)\n".encode("latin-1"), "E101"),
        ("binary.rbp", bytes(range(256)) * 40, "E102"),
        ("empty.rbp", b"", "E103"),
        ("blank.rbp", b"\n  \n\t\n", "E103"),
        ("nul.rbp", b"G0 Z1\nG0\x00 Z2\n", "E102"),
        ("long_line.rbp", b"G0 Z1 " + b"(" + b"x" * (1 << 20) + b")\n", "E104"),
        ("deep.rbp", b"G0 Z" + b"[" * 5000 + b"1" + b"]" * 5000 + b"\n", "E105"),
        ("unclosed.rbp", b"".join(b"O%d if [1]\n" % i for i in range(20000)), "E201"),
        ("garbage.rbp", b"".join(b"@@ %d\n" % i for i in range(5000)), "E110"),
    ],
    ids=lambda value: value if isinstance(value, str) else "",
)
def test_hostile_file_gets_a_diagnostic(tmp_path, name, data, code):
    path = tmp_path / name
    path.write_bytes(data)
    rc, report = check(path)
    assert rc == 1
    assert codes(report)[0] == code
    assert report["errors"] >= 1


def test_not_utf8_names_the_place(tmp_path):
    path = tmp_path / "latin1.rbp"
    path.write_bytes("G0 Z1\nG0 Z2 (Größe)\n".encode("latin-1"))
    _, report = check(path)
    diag = report["files"][0]["diagnostics"][0]
    assert (diag["line"], diag["column"]) == (2, 10)


def test_too_many_errors_stop_reading(tmp_path):
    path = tmp_path / "garbage.rbp"
    path.write_bytes(b"".join(b"@@ %d\n" % i for i in range(5000)))
    _, report = check(path)
    assert codes(report)[-1] == "E120"
    assert len(codes(report)) <= 201


@pytest.mark.slow
def test_400000_lines_are_checked(tmp_path):
    path = tmp_path / "huge.rbp"
    body = b"".join(b"G1 Z%d X1=%d.5\n" % (i % 900, (i % 900) // 20) for i in range(400_000))
    path.write_bytes(b"M10\nF100\n" + body + b"G0 Y1=2\n")
    rc, report = check(path)
    assert rc == 1
    (diag,) = [d for d in report["files"][0]["diagnostics"] if d["severity"] == "error"]
    assert (diag["code"], diag["line"]) == ("E413", 400_003)


def test_nested_loops_are_bounded_by_the_execution_budget(tmp_path):
    path = tmp_path / "nested.rbp"
    path.write_text("O1 repeat [900]\n O2 repeat [900]\n  #1 = [#1 + 1]\n O2 endrepeat\nO1 endrepeat\n")
    rc, report = check(path, "--max-iterations", "1000")
    assert rc == 1 and codes(report) == ["E310"]


def test_unreadable_file(tmp_path):
    path = tmp_path / "dir.rbp"
    path.mkdir()
    proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "check", str(path)], capture_output=True, timeout=60)
    assert proc.returncode == 2 and b"Traceback" not in proc.stderr


def _within_2_gb():
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_file_that_never_ends_is_refused_within_bounds(device):
    """A path may name a device that never ends (its size reads 0): every reader of a program or journal reads at
    most one byte more than such a file may hold, within 2 GB of address space, and says so."""
    for command, said in ((["check"], b"cannot read the file: it holds more than 64 MiB, more than a part program"),
                          (["fmt"], b"cannot read " + device.encode() + b": it holds more than 64 MiB"),
                          (["journal", "show"], b"is larger than 64 MB: not a journal rbcnc wrote")):
        proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", *command, device], capture_output=True, timeout=60,
                              preexec_fn=_within_2_gb)
        assert proc.returncode == 1 and b"Traceback" not in proc.stderr, (command, proc.stderr)
        assert said in proc.stdout + proc.stderr, (command, proc.stdout, proc.stderr)


def test_internal_error_is_a_diagnostic_not_a_traceback(monkeypatch):
    from rbcnc.interp import compile as compiling

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(compiling.Interpreter, "run", broken)
    result = compiling.compile_source("G0 Z1\n")
    assert [d.code for d in result.diagnostics] == ["E900"]
    assert "internal error" in result.diagnostics[0].message and result.internal_error


@pytest.mark.parametrize("line, code, corrected", [
    ("G72 R1500mm Q3 F3000", "E114", "G72 R1500 Q3 F3000"),
    ("G72 R0.9m Q3", "E114", "G72 R900 Q3"),
    ("MATERIAL 6061-T6", "E115", 'MATERIAL "6061-T6"'),
    ("TOLERANCE 0.5%", "E114", "TOLERANCE 0.5"),
    ("STOCK LENGTH=2400mm", "E114", "STOCK LENGTH=2400"),
    ("G72 R1000 A45deg (the bend)", "E114", "G72 R1000 A45"),
])
def test_common_slips_get_a_hint_with_the_line_corrected(line, code, corrected):
    from rbcnc.interp.compile import compile_source

    found = compile_source(f'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nG70 P8\n{line}\nM30\n')
    (diag,) = [d for d in found.diagnostics if d.is_error]
    assert diag.code == code and diag.line == 5
    assert diag.hint == f"write: {corrected}"
    fixed = compile_source(f'MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nG70 P8\n{corrected}\nM30\n')
    assert not [d for d in fixed.diagnostics if d.code.startswith("E1")]  # what the hint says parses
