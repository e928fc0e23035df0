"""Programs, profiles and curves as untrusted input: one test per attack, each
with the time and memory it must stay within.  The poisoning tests plant files
owned by another uid in a folder with mode 1777 (fork and setuid as root)."""

import hashlib
import json
import os
import pathlib
import pickle
import subprocess
import sys

import pytest

from rbcnc.forming.bends import Trial
from rbcnc.forming.curve import Curve
from rbcnc.store.curves import create_curve, read_curve, record_trial
from rbcnc.store.document import CurveFileError

CLI = [sys.executable, "-m", "rbcnc.cli"]
PROFILE = pathlib.Path(__file__).parent.parent / "rbcnc" / "machine" / "profiles" / "jing2023.yaml"


def check(*args, cwd=None, env=None, timeout=60):
    """`rbcnc check` in a subprocess: (process, its own peak RSS in MB); a run past `timeout` fails.

    The peak is measured by a small parent of its own (RUSAGE_CHILDREN of this test
    process would be the largest child the whole suite has run so far)."""
    proc = subprocess.run([sys.executable, "-c", _MEASURE, *CLI, "check", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env={**os.environ, **(env or {})})
    lines = proc.stderr.splitlines()
    peak = int(lines[-1].split("=", 1)[1]) / 1024 if lines and lines[-1].startswith("RBCNC_PEAK_KB=") else 0.0
    proc.stderr = "\n".join(lines[:-1]) + ("\n" if len(lines) > 1 else "")
    assert peak > 5, "the child's peak memory was not measured"
    return proc, peak


_MEASURE = (
    "import resource, subprocess, sys\n"
    "code = subprocess.run(sys.argv[1:]).returncode\n"
    "print(f'RBCNC_PEAK_KB={resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}', file=sys.stderr)\n"
    "sys.exit(code)\n"
)


def project(tmp_path) -> pathlib.Path:
    root = tmp_path / "proj"
    root.mkdir()
    (root / "rbcnc.toml").write_text("")
    return root


def as_other_user(func):
    """Run ``func`` in a child process as uid/gid 65534 (nobody)."""
    if os.geteuid() != 0:
        pytest.skip("planting files as another user needs root (fork and setuid)")
    pid = os.fork()
    if pid == 0:
        try:
            os.setgid(65534)
            os.setuid(65534)
            func()
            os._exit(0)
        except BaseException:
            import traceback

            traceback.print_exc()
            os._exit(1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


@pytest.fixture
def world():
    """A folder other users can reach (pytest's own tmp_path is private to this user)."""
    import shutil
    import tempfile

    folder = pathlib.Path(tempfile.mkdtemp(prefix="rbcnc-test-"))
    os.chmod(folder, 0o755)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def shared_tmp(base) -> pathlib.Path:
    folder = base / "shared-tmp"
    folder.mkdir()
    os.chmod(folder, 0o1777)
    return folder


def test_no_parser_cache_is_read_from_the_shared_temp_folder(tmp_path, world):
    """lark's cache was a pickle in the temp folder: now nothing is read or written there."""
    tmp = shared_tmp(world)
    marker = tmp_path / "pwned"

    def plant():  # as nobody: no imports here (the interpreter's files may not be readable to nobody)
        class Evil:
            def __reduce__(self):
                return (open, (str(marker), "w"))

        for name in ("lark", ".lark_cache", "rbcnc"):  # names an attacker may guess
            (tmp / (name + hashlib.md5(name.encode()).hexdigest() + ".tmp")).write_bytes(pickle.dumps(Evil()))
    as_other_user(plant)
    before = set(os.listdir(tmp))
    program = tmp_path / "p.rbp"
    program.write_text("M10\nG0 Z10\nM30\n")
    proc, _ = check(program, env={"TMPDIR": str(tmp), "XDG_CACHE_HOME": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists() and set(os.listdir(tmp)) == before


def test_the_shipped_parser_tables_are_the_grammars(monkeypatch):
    """The shipped tables were built from this grammar (its hash), with the lark of requirements.lock, and parse
    every corpus line as the grammar does; with another lark the parser is built from the grammar instead, and
    parses the same. `python -m rbcnc.lang.tables` rebuilds them."""
    import re

    import lark

    from rbcnc.lang import tables

    locked = re.search(r"(?m)^lark==(\S+)", (pathlib.Path(__file__).parent.parent / "requirements.lock").read_text())

    corpus = [line for path in sorted((pathlib.Path(__file__).parent / "programs").rglob("*.rbp"))
              for line in path.read_text(errors="replace").splitlines() if line.strip()]
    for shaped in (False, True):
        shipped = json.loads((pathlib.Path(tables.__file__).parent / tables.table_name(shaped)).read_text())
        assert shipped["grammar_sha256"] == tables.digest(tables.grammar_text(shaped))
        assert locked is not None and shipped["lark"] == locked.group(1)  # rebuilt when the lock moves lark
        fresh = tables.build(shaped)
        with monkeypatch.context() as patch:
            if shipped["lark"] == lark.__version__:
                patch.setattr(tables, "build", lambda *a, **k: pytest.fail(
                    f"lark {lark.__version__} no longer reads the tables it made (rbcnc/lang/tables.py _from_tables)"))
            loaded = tables.load(shaped)
        for line in corpus:
            try:
                want = fresh.parse(line + "\n")
            except Exception as exc:  # noqa: BLE001 - the same error both ways
                want = type(exc).__name__
            try:
                got = loaded.parse(line + "\n")
            except Exception as exc:  # noqa: BLE001
                got = type(exc).__name__
            assert got == want, line


def test_a_planted_profile_cache_cannot_widen_travel(tmp_path):
    """The profile cache is private (0700, owner checked) and keyed by content: a planted entry is never used."""
    cache = tmp_path / "cache"
    program = tmp_path / "p.rbp"
    program.write_text("M10\nG0 X1=500\nM30\n")
    env = {"XDG_CACHE_HOME": str(cache)}
    first, _ = check(program, env=env)
    assert first.returncode == 1 and "E513" in first.stdout
    folder = cache / "rbcnc"
    assert folder.is_dir() and folder.stat().st_mode & 0o777 == 0o700
    entries = list(folder.iterdir())
    assert entries and all(e.stat().st_mode & 0o077 == 0 for e in entries)
    os.chmod(folder, 0o777)  # a cache folder others could write to is not used at all …
    for entry in entries:  # … whatever it holds
        doc = json.loads(entry.read_text())
        doc["axes"]["X1"]["max"] = 600
        entry.write_text(json.dumps(doc))
    second, _ = check(program, env=env)
    assert second.returncode == 1 and "E513" in second.stdout
    os.chmod(folder, 0o700)
    for entry in entries:  # an entry others could write to is not used either
        os.chmod(entry, 0o666)
    third, _ = check(program, env=env)
    assert third.returncode == 1 and "E513" in third.stdout


def test_a_cache_folder_owned_by_another_user_is_not_used(world):
    cache = shared_tmp(world)

    def plant():
        (cache / "rbcnc").mkdir(mode=0o700)
    as_other_user(plant)
    from rbcnc.files import cache as usercache

    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(cache)
    try:
        assert usercache.folder() is None
    finally:
        if old is None:
            del os.environ["XDG_CACHE_HOME"]
        else:
            os.environ["XDG_CACHE_HOME"] = old


def test_a_yaml_alias_bomb_is_refused_at_once(tmp_path):
    root = project(tmp_path)
    bomb = ["rbcnc-machine: 1", 'a: &a ["x","x","x","x","x","x","x","x","x"]']
    for level in "bcdefghi":
        previous = chr(ord(level) - 1)
        bomb.append(f"{level}: &{level} [*{previous},*{previous},*{previous},*{previous},*{previous},*{previous},*{previous},*{previous},*{previous}]")
    (root / "bomb.yaml").write_text("\n".join(bomb) + "\n")
    program = root / "p.rbp"
    program.write_text('MACHINE "bomb.yaml"\nG0 Z1\nM30\n')
    proc, peak = check(program, env={"XDG_CACHE_HOME": str(tmp_path / "cache")})
    assert proc.returncode == 1 and "anchors and aliases are not allowed" in proc.stdout
    assert peak < 300
    assert not any((tmp_path / "cache").rglob("*.json"))  # nothing cached before validation


@pytest.mark.slow
def test_a_megabyte_of_lines_all_differing_in_shape_is_bounded_by_the_work_budget(tmp_path):
    program = tmp_path / "shapes.rbp"
    lines = [f"#<p{i}> = {i}" for i in range(90_000)]  # no two alike once the numbers are lifted out
    program.write_text("\n".join(lines)[: 1 << 20] + "\n")
    proc, peak = check(program)
    assert proc.returncode == 1 and "E310" in proc.stdout and "parsing the program spent" in proc.stdout
    line = int(proc.stdout.split("shapes.rbp:", 1)[1].split(":", 1)[0])
    assert 1000 < line < 90_000  # stopped part-way, where the budget ran out
    assert peak < 1024


@pytest.mark.slow
def test_nested_loops_are_bounded_by_the_work_budget(tmp_path):
    body = "\n".join(f"G1 Z{i % 2} F1000" for i in range(40))
    program = tmp_path / "loops.rbp"
    program.write_text(f"M10\nO100 repeat [10]\nO101 repeat [99999]\n{body}\nO101 endrepeat\nO100 endrepeat\nM30\n")
    proc, peak = check(program)
    assert proc.returncode == 1 and "E310" in proc.stdout and "loop at line 3" in proc.stdout
    assert peak < 1024  # the budget bounds it; a run that never ends fails at the subprocess timeout


def test_a_path_outside_the_project_is_refused_and_never_echoed(tmp_path):
    root = project(tmp_path)
    secrets = tmp_path / "secrets"
    secrets.mkdir()
    (secrets / "creds.yaml").write_text("rbcnc-machine: 1\nname: x\npassword: hunter2-SECRET\n")
    program = root / "p.rbp"
    program.write_text('MACHINE "../secrets/creds.yaml"\nG0 Z1\nM30\n')
    for fmt in ("text", "github", "json"):
        proc, _ = check("--format", fmt, program, env={"XDG_CACHE_HOME": str(tmp_path / "cache")})
        assert proc.returncode == 1 and "outside the program's project" in proc.stdout
        assert "hunter2" not in proc.stdout + proc.stderr
    assert not any((tmp_path / "cache").rglob("*.json"))
    allowed, _ = check("--allow-path", secrets, "--format", "github", program)
    assert allowed.returncode == 1 and "hunter2" not in allowed.stdout  # read, fails validation, not echoed
    assert "is not known" in allowed.stdout


def test_a_profile_with_an_unknown_key_says_what_was_meant(tmp_path):
    root = project(tmp_path)
    text = PROFILE.read_text().replace("position_accuracy:", "position_acuracy:")
    (root / "m.yaml").write_text(text)
    program = root / "p.rbp"
    program.write_text('MACHINE "m.yaml"\nG0 Z1\nM30\n')
    proc, _ = check(program)
    assert proc.returncode == 1 and "did you mean 'position_accuracy'" in proc.stdout


def _curve(tmp_path, name="c.yaml", trials=10):
    path = tmp_path / name
    create_curve(str(path), Curve("jing2023", "6063-T5", {"kind": "Z", "H": 40.0, "B": 20.0, "T": 2.0}))
    for i in range(trials):
        record_trial(str(path), Trial(15 + i * 0.3, 1400 - 40 * i))
    return path


def test_record_keeps_the_mode_and_writes_through_a_symlink(tmp_path):
    path = _curve(tmp_path, trials=1)
    os.chmod(path, 0o664)
    link = tmp_path / "link.yaml"
    link.symlink_to(path.name)
    record_trial(str(link), Trial(18.0, 1000.0))
    assert link.is_symlink() and path.stat().st_mode & 0o777 == 0o664
    assert len(read_curve(str(path)).trials) == 2


def test_a_curve_cut_at_a_line_boundary_is_an_error_not_fewer_trials(tmp_path):
    path = _curve(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    cut = [line for line in lines if not line.startswith("fit:")][:-3]  # three trials lost, cleanly
    path.write_text("".join(cut))
    before = path.read_bytes()
    with pytest.raises(CurveFileError, match="holds 10 trials but 7 were read"):
        read_curve(str(path))
    with pytest.raises(CurveFileError):
        record_trial(str(path), Trial(18.0, 1000.0))
    assert path.read_bytes() == before  # a refused file is never changed


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("\ntrials:", "\ntrails:", 1), "did you mean 'trials'"),
    (lambda t: t.replace("model: physics", "model: physics\nmodel: powerlaw"), "duplicate key"),
    (lambda t: t.replace("{d: 15", "{d: 75", 1), "past the machine's side-roll travel"),
    (lambda t: t.replace("{d: 15", "{d: -15", 1), "must be positive"),
    (lambda t: t.replace("{d: 15", "{d: .nan", 1), "must be a number (finite), not nan"),
])
def test_a_curve_with_bad_content_is_an_error_at_load(tmp_path, edit, message):
    path = _curve(tmp_path, trials=2)
    path.write_text(edit(path.read_text()))
    root = tmp_path
    (root / "rbcnc.toml").write_text("")
    program = root / "p.rbp"
    program.write_text('MATERIAL "6063-T5"\nSECTION Z H=40 B=20 T=2\nSTOCK LENGTH=1300\nCURVE "c.yaml"\nG70\nG72 R1000\nM30\n')
    proc, _ = check(program)
    assert proc.returncode == 1 and "E508" in proc.stdout and message in proc.stdout, proc.stdout


def test_numbers_beyond_a_double_and_long_dwells(tmp_path):
    big, dwell = tmp_path / "n.rbp", tmp_path / "d.rbp"
    big.write_text("G0 Z" + "9" * 400 + "\nM30\n")
    dwell.write_text("G4 P5\nG4 P700\nM30\n")
    proc, _ = check("--format", "json", big, dwell)
    found = {(d["code"], d["line"], d["column"]) for f in json.loads(proc.stdout)["files"] for d in f["diagnostics"]}
    assert found == {("E306", 1, 5), ("E412", 2, 4)}


def test_numbers_beyond_a_double_on_a_line_read_as_it_stands(tmp_path):
    """A line holding a '$' of its own is parsed exactly, with no number lifted out to check: its
    numbers beyond a double are E306 all the same (an N of 400 digits was an internal error, E900)."""
    path = tmp_path / "x.rbp"
    path.write_text("N" + "9" * 400 + " ($5)\nM10\nF100\nG1 Z" + "9" * 400 + " (costs $2)\nM30\n")
    proc, _ = check("--format", "json", path)
    found = {(d["code"], d["line"], d["column"]) for f in json.loads(proc.stdout)["files"] for d in f["diagnostics"]}
    assert found == {("E306", 1, 2), ("E306", 4, 5)}, proc.stdout


def test_a_broken_line_with_a_long_run_of_digits_is_read_once(tmp_path):
    """The slips a broken line is searched for (a unit or a per cent after a number) read a run of
    digits once: a 4 000-digit line took minutes when the search tried every way to split it."""
    path = tmp_path / "x.rbp"
    path.write_text("[1e" + "9" * 4000 + "MATERIAL G0X1=(c 12)[#11e999<a>$#105]\nG1 Z" + "9" * 300 + "mm X1=5\n")
    proc, _ = check("--format", "json", path)
    found = [(d["code"], d["line"]) for f in json.loads(proc.stdout)["files"] for d in f["diagnostics"]]
    assert found[0] == ("E110", 1) and ("E114", 2) in found, proc.stdout


def test_a_stock_longer_than_any_machine_bends_is_checked_in_bounded_time(tmp_path):
    """STOCK LENGTH=1e30 puts the last segment's end there: the segments' index counted its 1e29 buckets, and the
    check never ended (hypothesis found it). Now such a segment is kept apart, and a program of it is checked
    as any other."""
    frame = (pathlib.Path(__file__).parent.parent / "programs" / "z-frame.rbp").read_text()
    for length in ("9" * 30, "1e300", "9" * 400):
        program = tmp_path / "long.rbp"
        program.write_text(frame.replace("STOCK LENGTH=1300", f"STOCK LENGTH={length}"))
        proc = subprocess.run([sys.executable, "-m", "rbcnc.cli", "check", "--format", "json", str(program)],
                              capture_output=True, text=True, timeout=60)
        codes = [d["code"] for f in json.loads(proc.stdout)["files"] for d in f["diagnostics"]]
        assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr and "E900" not in codes, (length, codes)


def test_the_segments_index_finds_every_neighbour_of_a_segment_past_its_span():
    from types import SimpleNamespace

    from rbcnc.interp.draft import Segments

    segments = Segments()
    pieces = [(0, 100), (5e29, 1e30), (200, 300), (float("-inf"), 50), (1e6, 1e6 + 20)]
    for start, end in pieces:
        segments.append(SimpleNamespace(start=start, end=end))
    for low, high in ((90, 210), (0, 1e30), (1e6 + 5, 1e6 + 6), (-1e40, -1e39), (7e29, 8e29)):
        overlapping = [p for p in pieces if min(p[1], high) >= max(p[0], low)]
        found = [(s.start, s.end) for s in segments.near(low, high)]
        assert set(overlapping) <= set(found), (low, high, found)  # a superset of the overlapping ones ...
        assert found == [p for p in pieces if p in found]  # ... in program order
