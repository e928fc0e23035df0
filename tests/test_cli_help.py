"""The CLI as a person meets it: every help parses, every option says what it does,
every example in every help runs and exits as it says, listings, completion."""

import json
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
import time

import click
import pytest

from rbcnc.cli.main import main

from .golden import HERE

ROOT = HERE.parent.parent
CLI = [sys.executable, "-m", "rbcnc.cli"]
EXAMPLE = re.compile(r"^\s+\$ (rbcnc .*?)(?:\s+#\s*(.*))?$")


def command(path):
    """The command at ``path``, through click's own lookup (the top level imports a command's module when asked)."""
    cmd = main
    for name in path:
        cmd = cmd.get_command(click.Context(cmd), name)
    return cmd


def commands():
    def walk(cmd, path):
        yield path, cmd
        if isinstance(cmd, click.Group):
            for name in cmd.list_commands(click.Context(cmd)):
                yield from walk(command(path + [name]), path + [name])

    return list(walk(main, []))


def rbcnc(*args, cwd=None, env=None, timeout=120):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env={**os.environ, **(env or {})})


def test_the_top_level_list_has_one_complete_sentence_per_command():
    listing = rbcnc("--help").stdout
    rows = [line.strip() for line in listing.split("Commands:")[1].splitlines() if line.strip()]
    assert len(rows) == len(main.list_commands(click.Context(main))) == 23
    for row in rows:
        name, summary = row.split(None, 1)
        assert summary.endswith(".") and "..." not in summary and summary[0].isupper(), row


@pytest.mark.parametrize("path", [p for p, _ in commands()], ids=lambda p: " ".join(p) or "rbcnc")
def test_every_help_parses_and_every_option_says_what_it_does(path):
    cmd = command(path)
    proc = rbcnc(*path, "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("Usage:"), proc.stderr
    for param in cmd.params:
        if isinstance(param, click.Option) and param.name != "help":
            assert param.help, f"rbcnc {' '.join(path)} {param.opts[0]} has no description"
            assert param.opts[0] in proc.stdout
    if path:
        assert "Examples:" in proc.stdout and "  $ rbcnc " in proc.stdout


def _examples(path):
    text = rbcnc(*path, "--help").stdout
    return [EXAMPLE.match(line).groups() for line in text.split("Examples:")[-1].splitlines() if EXAMPLE.match(line)]


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p, _ in commands() if p], ids=lambda p: " ".join(p))
def test_every_example_in_every_help_runs_and_exits_as_it_says(path, tmp_path, drives):
    shutil.copytree(ROOT / "programs", tmp_path / "programs")
    sim = database = None
    examples = _examples(path)
    assert len(examples) >= 2, examples
    for command, comment in examples:
        comment = comment or ""
        if "modbus://127.0.0.1:5020" in command:
            sim = sim or drives(speedup=1000)
            command = command.replace("modbus://127.0.0.1:5020", sim.url)
        env = None
        if "@db.shop:5432/rbcnc" in command:  # the shop's database store: a real server of the tests' own
            database = database or _database(upgraded=path[0] != "db")
            command = re.sub(r"postgresql://\w+@db\.shop:5432/rbcnc", database, command)
            env = {"PGPASSWORD": _role_password()}
        args = shlex.split(command)[1:]
        if args[:1] == ["drive-sim"]:
            args = [a if a != "5020" else str(_free_port()) for a in args]
        expanded = []
        for arg in args:
            matches = sorted(tmp_path.glob(arg)) if "*" in arg else []
            expanded.extend(str(m.relative_to(tmp_path)) for m in matches) if matches else expanded.append(arg)
        if "runs until Ctrl-C" in comment:
            proc = subprocess.Popen([*CLI, *expanded], cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE)
            if args[:1] == ["lsp"]:  # it says nothing until its editor speaks: alive is all there is to see
                time.sleep(0.5)
            else:  # a server says where it listens as soon as it does
                banner = _first_line(proc.stderr, 30)
                assert "listening on" in banner or "console on http" in banner, banner
            assert proc.poll() is None, proc.stderr.read()
            proc.terminate()
            proc.wait(10)
            continue
        want = int(re.search(r"exits (\d+)", comment).group(1)) if "exits" in comment else 0
        proc = rbcnc(*expanded, cwd=tmp_path, env=env)
        assert proc.returncode == want, f"$ {command}\n{proc.stdout}\n{proc.stderr}"


def _first_line(stream, timeout: float) -> str:
    """The first line a subprocess writes to ``stream``, or "" if it writes none within ``timeout`` s."""
    import selectors

    with selectors.DefaultSelector() as selector:
        selector.register(stream, selectors.EVENT_READ)
        return stream.readline().decode() if selector.select(timeout) else ""


def _database(upgraded=True):
    """An empty database on a PostgreSQL server started once for these tests."""
    from .pgkit import Server, binaries

    if binaries() is None and not os.environ.get("RBCNC_CI"):
        pytest.skip("no PostgreSQL server binaries on this machine")
    server = getattr(_database, "server", None)
    if server is None:
        server = _database.server = Server()
        import atexit

        atexit.register(server.stop)
    url = server.database()
    if upgraded:
        done = rbcnc("db", "upgrade", url, env={"PGPASSWORD": _role_password()})
        assert done.returncode == 0, done.stderr
    return url


def _role_password():
    from .pgkit import ROLE_PASSWORD

    return ROLE_PASSWORD


def _free_port():
    from .linkkit import free_port

    return free_port()


def test_listings_in_text_and_json():
    names = [m["name"] for m in json.loads(rbcnc("materials", "--json").stdout)]
    assert names == ["6063-T5", "6061-T6", "2024-T3", "7075-T6", "Q235", "S355", "304"]
    s355 = json.loads(rbcnc("materials", "s355", "--json").stdout)
    assert s355["yield_mpa"] == 355 and "EN 10025-2" in s355["source"] and s355["plant"]["swift_n"] > 0
    assert "EN 10025-2" in rbcnc("materials", "S355").stdout
    unknown = rbcnc("materials", "S353")
    assert unknown.returncode == 1 and "did you mean S355" in unknown.stderr
    kinds = json.loads(rbcnc("sections", "--json").stdout)
    assert [k["kind"] for k in kinds] == ["RECT", "Z", "CHANNEL", "TEE", "ANGLE", "BOX", "TUBE"]
    assert all(k["example"].startswith(f"SECTION {k['kind']} ") for k in kinds)
    machine = json.loads(rbcnc("machines", "jing2023", "--json").stdout)
    assert machine["rolls"]["side_diameter"] == 104 and machine["link"]["bases"]["X1"] == 32
    assert machine["limits"]["side_roll_force_kN"] == 10
    assert "jing2023" in rbcnc("machines").stdout
    assert rbcnc("machines", "jing2032").returncode == 1
    codes = rbcnc("help", "codes").stdout
    assert "G72" in codes and "roll bending" in codes
    assert "E510" in rbcnc("help", "diagnostics").stdout and "limits" in rbcnc("help", "profile").stdout


def test_tables_are_not_wrapped_when_piped():
    table = rbcnc("dry-run", ROOT / "programs" / "z-frame.rbp").stdout
    rows = [line for line in table.splitlines() if line.startswith("│")]
    assert len(rows) == 20  # one line per operation, none folded


def complete(words, env_name="bash_complete"):
    env = {"_RBCNC_COMPLETE": env_name, "COMP_WORDS": " ".join(["rbcnc", *words]), "COMP_CWORD": str(len(words))}
    return rbcnc(env=env).stdout


def test_shell_completion_offers_commands_options_materials_sections_and_machines():
    assert "plain,verify" in complete(["ver"]).replace("\n", ",")
    assert "--physics" in complete(["verify", "--ph"])
    assert "6063-T5" in complete(["curve", "new", "c.yaml", "--material", "60"])
    assert "Z H=40 B=20 T=2" in complete(["forming", "feed", "--section", "Z"])
    assert "jing2023" in complete(["machines", "ji"])
    script = rbcnc(env={"_RBCNC_COMPLETE": "bash_source"}).stdout
    assert "complete" in script and "_RBCNC_COMPLETE" in script


@pytest.mark.parametrize("args", [["materials"], ["compile", "programs/z-frame.rbp"],
                                  ["curve", "predict", "--radius", "1000", "tests/programs/ok/sections.curve.yaml"]])
def test_a_reader_that_goes_away_is_not_an_error_message(args):
    """``rbcnc … | head``: the pipe closes before rbcnc writes; no message, no traceback, exit 1 (click's way)."""
    proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            cwd=pathlib.Path(__file__).parent.parent)
    proc.stdout.close()  # before the child has written anything
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    assert b"error:" not in err and b"Broken pipe" not in err and b"Traceback" not in err
