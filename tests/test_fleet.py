"""The curve store on PostgreSQL: a real server started by the tests (tests/pgkit.py)."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from .linkkit import PROGRAMS, free_port
from .pgkit import ROLE_PASSWORD, binaries

pytestmark = pytest.mark.slow  # a PostgreSQL server of its own: left out of the fast subset (-m 'not slow')

if binaries() is None:
    if os.environ.get("RBCNC_CI"):
        raise RuntimeError("CI needs PostgreSQL for the fleet store's tests (.ci/run installs the postgresql package)")
    pytest.skip("no PostgreSQL server binaries on this machine (apt-get install postgresql)", allow_module_level=True)

CLI = [sys.executable, "-m", "rbcnc.cli"]
SQLISH = "x'); DROP TABLE rbcnc_trials; -- \"; SELECT pg_sleep(10);"


@pytest.fixture(scope="module")
def server():
    from .pgkit import Server

    made = Server()
    yield made
    made.stop()


@pytest.fixture
def store(server, monkeypatch):
    """A new database, upgraded, with the test role's password where libpq looks for it."""
    monkeypatch.setenv("PGPASSWORD", ROLE_PASSWORD)
    url = server.database()
    from rbcnc.store import postgres

    postgres.upgrade(url)
    return url


def rbcnc(*args, env=None, cwd=None, timeout=60):
    full = dict(os.environ, **(env or {}))
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, env=full, cwd=cwd, timeout=timeout)


def new_z40(ref):
    made = rbcnc("curve", "new", ref, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    assert made.returncode == 0, made.stderr
    return made


# ---------------------------------------------------------------------- migrations
def test_upgrade_from_empty_and_from_every_earlier_version_is_idempotent(server, monkeypatch):
    from rbcnc.store import postgres

    monkeypatch.setenv("PGPASSWORD", ROLE_PASSWORD)
    for start in range(0, postgres.LATEST + 1):
        url = server.database()
        if start:
            assert postgres.upgrade(url, to=start) == (0, start)
        first = rbcnc("db", "upgrade", url)
        again = rbcnc("db", "upgrade", url)
        assert first.returncode == 0 and again.returncode == 0, first.stderr
        expected = "up to date" if start == postgres.LATEST else f"schema version {start} -> {postgres.LATEST}"
        assert expected in first.stdout and "up to date" in again.stdout
        with server.connect("postgres", "admin-pw-for-tests", url.rsplit("/", 1)[1]) as conn:
            versions = [row[0] for row in conn.execute("SELECT version FROM rbcnc_schema ORDER BY version")]
            columns = {row[0] for row in conn.execute(
                "SELECT column_name FROM information_schema.columns WHERE table_name = 'rbcnc_trials'")}
        assert versions == list(range(1, postgres.LATEST + 1))
        assert {"recorded_by", "recorded_host", "recorded_role", "run_record"} <= columns


def test_a_database_behind_the_schema_is_refused_with_the_next_step(server, monkeypatch):
    from rbcnc.store import postgres

    monkeypatch.setenv("PGPASSWORD", ROLE_PASSWORD)
    url = server.database()
    empty = rbcnc("curve", "show", f"{url}#z40")
    postgres.upgrade(url, to=1)
    older = rbcnc("curve", "show", f"{url}#z40")
    for answer in (empty, older):
        assert answer.returncode == 1 and f"run rbcnc db upgrade {url}" in answer.stderr
        assert "Traceback" not in answer.stderr


# ---------------------------------------------------------------------- curves by name
def test_a_curve_in_the_database_works_as_a_file_does(store, tmp_path):
    ref = f"{store}#z40"
    new_z40(ref)
    again = rbcnc("curve", "new", ref, "--material", "6063-T5", "--section", "Z H=40 B=20 T=2")
    recorded = rbcnc("curve", "record", ref, "--feed", "19.3", "--radius", "1004", "--note", SQLISH, "--program", SQLISH)
    second = rbcnc("curve", "record", ref, "--feed", "22.1", "--radius", "806")
    shown = json.loads(rbcnc("curve", "show", "--json", ref).stdout)
    predicted = rbcnc("curve", "predict", ref, "--radius", "1000")
    plotted = rbcnc("curve", "plot", ref, "-o", tmp_path / "z40.svg")
    history = json.loads(rbcnc("curve", "history", ref, "--radius", "1000", "--json").stdout)
    assert again.returncode == 1 and "already exists" in again.stderr
    assert recorded.returncode == 0 and second.returncode == 0, recorded.stderr + second.stderr
    assert [(t["d"], t["R"]) for t in shown["trials"]] == [(19.3, 1004.0), (22.1, 806.0)]
    assert shown["trials"][0]["note"] == SQLISH and shown["trials"][0]["program"] == SQLISH  # stored verbatim
    assert predicted.returncode == 0 and "R1000 -> d =" in predicted.stdout
    assert plotted.returncode == 0 and (tmp_path / "z40.svg").read_bytes().lstrip().startswith(b"<?xml")
    import getpass
    import socket

    rows = history["trials"]
    assert [r["seq"] for r in rows] == [1, 2]
    assert all(r["user"] == getpass.getuser() and r["host"] == socket.gethostname() and r["role"] == "rbcnc" for r in rows)
    assert history["prior_feed"] != rows[0]["feed_after"] and rows[1]["regime"] == "fit"
    assert rows[0]["change_mm"] == pytest.approx(rows[0]["feed_after"] - history["prior_feed"])
    text = rbcnc("curve", "history", ref, "--radius", "1000")
    assert text.returncode == 0 and f"{getpass.getuser()}@{socket.gethostname()}" in text.stdout


def test_the_store_is_found_by_machine_material_and_section_and_records_runs(store, tmp_path):
    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    env = {"RBCNC_CURVES": store}
    before = rbcnc("compile", "--explain", program, env=env)
    learnt = rbcnc("run", "--learn", program, "--curves", store)
    after = rbcnc("compile", "--explain", program, env=env)
    first_run = json.loads((tmp_path / "z.runs.jsonl").read_text().splitlines()[-1])
    assert rbcnc("run", program, env=env).returncode == 0  # the second part, bent with the learnt curve
    recorded = rbcnc("record", program, "--radius", "1003.5", "--curves", store)
    twice = rbcnc("record", program, "--radius", "1003.5", "--curves", store)  # the same part again
    replaced = rbcnc("record", program, "--radius", "1004.0", "--curves", store, "--replace")
    checked = rbcnc("check", program, env=env)
    assert "[prior]" in before.stdout and learnt.returncode == 0, learnt.stderr
    assert f"created and recorded into {store}#jing2023_6063-T5_Z-" in learnt.stdout
    assert "[one-trial]" in after.stdout and f"curve: {store}#" in after.stdout
    assert recorded.returncode == 0, recorded.stderr
    assert twice.returncode == 1 and "recorded already: trial 2, R 1003.50 mm" in twice.stderr
    assert replaced.returncode == 0 and "replacing the earlier R 1003.50 mm" in replaced.stdout, replaced.stderr
    assert checked.returncode == 0 and "W502" not in checked.stderr
    record = json.loads((tmp_path / "z.runs.jsonl").read_text().splitlines()[-1])
    assert record["curve"]["path"].startswith(f"{store}#jing2023_6063-T5_Z-") and record["curve"]["trials"] == 1
    history = json.loads(rbcnc("curve", "history", record["curve"]["path"], "--json").stdout)["trials"]
    assert [h["run_record"]["when"] for h in history] == [first_run["when"], record["when"]]  # one trial a part
    assert history[1]["R"] == 1004.0
    assert all(h["run_record"]["program"] == str(program) and h["run_record"]["line"] == 14 for h in history)


def test_push_and_pull_round_trip_exactly(store, tmp_path):
    original = tmp_path / "z40.yaml"
    new_z40(original)
    for feed, radius, note in (("19.3", "1004", "first"), ("22.1", "806", SQLISH), ("14.25", "1490.125", None)):
        extra = ["--note", note] if note else []
        assert rbcnc("curve", "record", original, "--feed", feed, "--radius", radius, *extra).returncode == 0
    pushed = rbcnc("curve", "push", original, f"{store}#z40 shop floor")
    back = tmp_path / "back.yaml"
    pulled = rbcnc("curve", "pull", f"{store}#z40 shop floor", back)
    twice = rbcnc("curve", "push", original, f"{store}#another")
    over = rbcnc("curve", "pull", f"{store}#z40 shop floor", back)
    assert pushed.returncode == 0 and pulled.returncode == 0, pushed.stderr + pulled.stderr
    assert back.read_bytes() == original.read_bytes()
    assert twice.returncode == 1 and "already holds the curve of this machine, material and section" in twice.stderr
    assert over.returncode == 1 and "already exists" in over.stderr and back.read_bytes() == original.read_bytes()


# ---------------------------------------------------------------------- failures
def test_an_unreachable_server_is_named(tmp_path):
    port = free_port()
    url = f"postgresql://rbcnc@127.0.0.1:{port}/shop"
    program = tmp_path / "z.rbp"
    program.write_text((PROGRAMS / "z-frame.rbp").read_text())
    shown = rbcnc("curve", "show", f"{url}#z40", timeout=120)  # a hang fails; the speed is bench/store_speed.py's
    checked = rbcnc("check", program, "--curves", url, timeout=120)
    upgraded = rbcnc("db", "upgrade", url, timeout=120)
    for answer in (shown, checked, upgraded):
        assert answer.returncode == 1, answer.stderr
        assert f"127.0.0.1:{port}" in answer.stderr + answer.stdout and "Connection refused" in answer.stderr + answer.stdout
        assert "Traceback" not in answer.stderr
    assert "E508" in checked.stdout + checked.stderr and "W502" not in checked.stdout + checked.stderr  # never the prior


def test_bad_credentials_and_passwords_never_shown(store, tmp_path):
    wrong = rbcnc("curve", "show", f"{store}#z40", env={"PGPASSWORD": "not-the-password"})
    in_url = rbcnc("curve", "show", store.replace("rbcnc@", "rbcnc:hunter2secret@") + "#z40")
    pgpass = tmp_path / "pgpass"
    host, port = store.split("@")[1].split("/")[0].split(":")
    pgpass.write_text(f"{host}:{port}:*:rbcnc:{ROLE_PASSWORD.replace(':', chr(92) + ':')}\n")
    pgpass.chmod(0o600)
    new_z40(f"{store}#z40")
    from_file = rbcnc("curve", "show", f"{store}#z40", env={"PGPASSWORD": "", "PGPASSFILE": str(pgpass)})
    assert wrong.returncode == 1 and "password authentication failed" in wrong.stderr
    assert host in wrong.stderr and "not-the-password" not in wrong.stderr + wrong.stdout
    assert in_url.returncode == 1 and "PGPASSWORD" in in_url.stderr and "hunter2secret" not in in_url.stderr
    assert from_file.returncode == 0, from_file.stderr


# ---------------------------------------------------------------------- many writers
WRITER = r"""
import os, sys, time
sys.path.insert(0, os.getcwd())
from rbcnc.forming.bends import Trial
from rbcnc.store.curves import record_trial
ref, me, count, hold = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
if hold:
    import psycopg
    real = psycopg.Connection.commit
    calls = [0]
    def commit(self):  # one transaction per record: at the hold-th, the trial is inserted, not committed
        calls[0] += 1
        if calls[0] == hold:
            print("holding", flush=True)
            time.sleep(600)
        return real(self)
    psycopg.Connection.commit = commit
for n in range(count):
    record_trial(ref, Trial(15.0 + me + n / 100.0, 1000.0 + me * 100 + n, None, f"writer {me}", f"{me}:{n}"))
    print(f"done {me}:{n}", flush=True)
"""


def test_eight_writers_lose_nothing_and_a_killed_one_leaves_nothing_half_written(store, server):
    ref = f"{store}#z40"
    new_z40(ref)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    writers = []
    for me in range(8):
        hold = 6 if me == 3 else 0  # writer 3 stops inside its 6th record's transaction
        writers.append(subprocess.Popen([sys.executable, "-c", WRITER, ref, str(me), "20", str(hold)], cwd=root,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        env=dict(os.environ, PGPASSWORD=ROLE_PASSWORD)))
    killed = writers[3]
    reported = {me: [] for me in range(8)}
    for line in killed.stdout:
        if line.startswith("done"):
            reported[3].append(line.split()[1])
        if line.startswith("holding"):
            break
    time.sleep(0.5)  # the others queue on the curve's row lock meanwhile
    killed.send_signal(signal.SIGKILL)
    killed.wait(10)
    for me, proc in enumerate(writers):
        if me == 3:
            continue
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        reported[me] = [line.split()[1] for line in out.splitlines() if line.startswith("done")]
    with server.connect("postgres", "admin-pw-for-tests", store.rsplit("/", 1)[1]) as conn:
        rows = conn.execute("SELECT seq, note, d, r, recorded_by FROM rbcnc_trials t JOIN rbcnc_curves c "
                            "ON c.id = t.curve_id WHERE c.name = 'z40' ORDER BY seq").fetchall()
    notes = [row[1] for row in rows]
    assert sorted(notes) == sorted(note for found in reported.values() for note in found)  # every committed one
    assert len(reported[3]) == 5 and all(len(reported[me]) == 20 for me in range(8) if me != 3)
    assert [row[0] for row in rows] == list(range(1, len(rows) + 1))  # no gap, no duplicate
    for _seq, note, d, r, _ in rows:  # each trial whole: its feed and radius are its own
        me, n = map(int, note.split(":"))
        assert d == pytest.approx(15.0 + me + n / 100.0) and r == 1000.0 + me * 100 + n
    for me in range(8):  # each writer's records in its own order
        mine = [int(note.split(":")[1]) for note in notes if note.startswith(f"{me}:")]
        assert mine == sorted(mine)


def test_the_console_on_the_database_store(store, tmp_path):
    import re

    from .consolekit import client, post, shop_folder, wait_state

    folder = shop_folder(tmp_path)
    http, _ = client(folder, curves=store)
    with http:
        before = http.get("/programs/z-frame.rbp").text
        started = post(http, "/programs/z-frame.rbp/run", {"on": "sim"})
        assert started.status_code == 303, started.text
        wait_state(http, ("done",))
        recorded = post(http, "/run/record", {"r14": "1011.1"})
        curve = http.get(recorded.headers["location"])
        plot = http.get(recorded.headers["location"].split("?")[0] + "/plot.svg")
        after = http.get("/programs/z-frame.rbp").text
        history = http.get("/programs/z-frame.rbp/history").text
        missing = http.get("/curves/nothing-here")
    assert recorded.status_code == 303 and recorded.headers["location"].startswith("/curves/jing2023_6063-T5_Z-")
    assert "1 011.10" in curve.text and plot.status_code == 200
    feeds = lambda html: re.findall(r"<td>(\d+\.\d{3})</td>", html)  # noqa: E731
    assert feeds(before) != feeds(after)  # the list's check knew the store changed
    assert "+1.11 %" in history
    assert missing.status_code == 404
    assert not (folder / "curves").exists()  # nothing went to a folder


def test_the_roles_of_docs_fleet_md_can_do_what_it_says(store, server):
    """The grants in docs/fleet.md, applied as written: a machine's role records, the CI role reads only."""
    import pathlib
    import re

    from psycopg import sql

    doc = (pathlib.Path(__file__).parent.parent / "docs" / "fleet.md").read_text()
    grants = [line.split("--")[0].strip() for block in re.findall(r"```sql\n(.*?)```", doc, re.S)
              for line in block.splitlines() if line.startswith("GRANT")]
    assert len(grants) >= 4
    database = store.rsplit("/", 1)[1]
    with server.admin.cursor() as cur:
        for role in ("press4", "ci"):
            cur.execute(sql.SQL("CREATE ROLE {} LOGIN PASSWORD {}").format(sql.Identifier(role), sql.Literal("pw-" + role)))
    with server.connect("postgres", "admin-pw-for-tests", database) as conn:
        for grant in grants:
            conn.execute(grant)
    new_z40(f"{store}#z40")
    machine = store.replace("rbcnc@", "press4@")
    ci = store.replace("rbcnc@", "ci@")
    recorded = rbcnc("curve", "record", f"{machine}#z40", "--feed", "19.3", "--radius", "1004",
                     env={"PGPASSWORD": "pw-press4"})
    made = rbcnc("curve", "new", f"{machine}#z50", "--material", "6063-T5", "--section", "Z H=50 B=20 T=2",
                 env={"PGPASSWORD": "pw-press4"})
    shown = rbcnc("curve", "show", f"{ci}#z40", env={"PGPASSWORD": "pw-ci"})
    refused = rbcnc("curve", "record", f"{ci}#z40", "--feed", "19.3", "--radius", "1004", env={"PGPASSWORD": "pw-ci"})
    history = json.loads(rbcnc("curve", "history", f"{store}#z40", "--json").stdout)["trials"]
    assert recorded.returncode == 0 and made.returncode == 0, recorded.stderr + made.stderr
    assert shown.returncode == 0 and "1004" in shown.stdout
    assert refused.returncode == 1 and "may not" in refused.stderr and "Traceback" not in refused.stderr
    assert [h["role"] for h in history] == ["press4"]


def test_a_program_cannot_name_a_database_curve(store, tmp_path):
    """A program is untrusted: its CURVE names a file only, so a program never makes rbcnc connect anywhere."""
    new_z40(f"{store}#z40")
    program = tmp_path / "z.rbp"
    text = (PROGRAMS / "z-frame.rbp").read_text()
    program.write_text(text.replace("TOLERANCE 0.5", f'TOLERANCE 0.5\nCURVE "{store}#z40"'))
    checked = rbcnc("check", program)
    assert checked.returncode == 1 and "E508" in checked.stdout + checked.stderr
    assert "Traceback" not in checked.stderr


def test_one_round_of_queries_per_compile_not_per_pass(store, monkeypatch, tmp_path):
    """A three-radius frame (nine passes and pre-bends, each a feed from the curve) asks the store once."""
    import psycopg

    from rbcnc.interp.compile import compile_file
    from rbcnc.interp.interpreter import Options

    program = tmp_path / "three.rbp"
    program.write_text((PROGRAMS / "three-radius-frame.rbp").read_text())
    assert rbcnc("run", "--learn", program, "--curves", store).returncode == 0  # the store holds its curve
    executed = []
    real = psycopg.Cursor.execute

    def counting(self, query, params=None, **kwargs):
        executed.append(query)
        return real(self, query, params, **kwargs)

    monkeypatch.setattr(psycopg.Cursor, "execute", counting)
    compiled = compile_file(str(program), Options(curves_dir=store))
    assert not compiled.errors and len(compiled.explanations) >= 9, compiled.diagnostics
    assert all(e.regime == "fit" and e.curve.startswith(store) for e in compiled.explanations.values())
    pinged = executed[:1] == ["SELECT 1"]  # a connection this process made before is checked first
    assert len(executed) - pinged <= 4, executed  # the schema version (2), the curve, its trials


def test_a_connection_the_server_closed_is_replaced(store, server, monkeypatch):
    """A long-lived process (the console) keeps its connection; when the server drops it, the next use reconnects."""
    from rbcnc.forming.bends import Trial
    from rbcnc.store import postgres

    new_z40(f"{store}#z40")
    postgres.read(f"{store}#z40")
    database = store.rsplit("/", 1)[1]
    with server.admin.cursor() as cur:
        cur.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = %s AND pid <> "
                    "pg_backend_pid()", (database,))
    postgres.record(f"{store}#z40", Trial(19.3, 1004.0))
    assert [t.R for t in postgres.read(f"{store}#z40").trials] == [1004.0]


def test_first_records_at_once_all_land_in_the_curve_one_of_them_makes(store, server, tmp_path):
    """No curve in the store yet; four parts recorded at the same moment: one record makes the curve, the
    others find it in the same moment's store, and every trial is kept (five tries, fresh databases)."""
    from rbcnc.store import postgres

    from .linkkit import PROGRAMS

    programs = []
    for number in range(4):
        program = tmp_path / f"z{number}.rbp"
        program.write_text((PROGRAMS / "z-frame.rbp").read_text())
        assert rbcnc("run", program, "--seed", str(number), "--curves", store).returncode == 0
        programs.append(program)
    kept = 0
    for _ in range(5):
        url = server.database()
        postgres.upgrade(url)
        recorders = [subprocess.Popen([*CLI, "record", str(p), "--radius", str(990 + i), "--line", "14",
                                       "--curves", url], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                     for i, p in enumerate(programs)]
        for recorder in recorders:
            _, err = recorder.communicate(timeout=120)
            assert recorder.returncode == 0, err
        found = postgres.find(url, "jing2023", "6063-T5", {"kind": "Z", "H": 40.0, "B": 20.0, "T": 2.0})
        assert found is not None
        kept += len(postgres.read(found).trials)
    assert kept == 20
