"""The OPC UA server, through asyncua's client: browse, read, subscribe, Start, Stop, events, security."""

import asyncio
import os
import stat

import pytest

from .consolekit import post, shop_folder, wait_state
from .opcuakit import METHODS, PASSWORD, PATHS, USER, Events, Machine, at, call, connected, machine_node, read, until

BAD = "O1 if\nO1 endif\n%\n"  # does not pass the checker (E211)


@pytest.fixture
def machine(tmp_path):
    made = []

    def start(*args, **kwargs):
        folder = kwargs.pop("folder", None) or shop_folder(tmp_path)
        (folder / "broken.rbp").write_text(BAD)
        kwargs.setdefault("users", () if made else ((USER, PASSWORD),))  # (the users file is the test's own)
        found = Machine(folder, tmp_path, *args, **kwargs)
        made.append(found)
        return found

    yield start
    for found in made:
        found.close()


def test_every_browse_path_of_the_spec_reads_with_its_type(machine):
    from asyncua import ua

    m = machine()

    async def main():
        async with connected(m.url) as client:
            found = {}
            for path, kind in PATHS.items():
                node = await at(client, path)
                value = await node.read_data_value()
                assert value.StatusCode.is_good(), path
                assert value.Value.VariantType == getattr(ua.VariantType, kind), (path, value.Value.VariantType)
                found[path] = value.Value.Value
            for path in METHODS:
                node = await at(client, path)
                assert await node.read_node_class() == ua.NodeClass.Method, path
            start = await at(client, "Job/Start")
            arguments = await (await start.get_child(["0:InputArguments"])).read_value()
            outputs = await (await start.get_child(["0:OutputArguments"])).read_value()
            machine_object, _ = await machine_node(client)
            notifier = await machine_object.read_event_notifier()
            machinery = await client.get_namespace_index("http://opcfoundation.org/UA/Machinery/")
            types = {path: await (await at(client, path)).read_type_definition()
                     for path in ("Identification", "MachineryBuildingBlocks/MachineryItemState",
                                  "MachineryBuildingBlocks/MachineryOperationMode")}
            state_id = await (await at(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState/Id")).read_value()
            state = (await client.get_node(state_id).read_browse_name()).Name
            names = [(await node.read_browse_name()).Name for node in await (await at(client, "Identification")).get_children()]
            return found, [a.Name for a in arguments], [a.Name for a in outputs], notifier, types, machinery, state, names

    found, arguments, outputs, notifier, types, machinery, state, names = asyncio.run(main())

    async def by_namespaces():  # as a client of another implementation resolves them: by browse path, with the
        from asyncua import ua  # namespaces docs/opcua.md gives each browse name

        async with connected(m.url) as client:
            index = {uri: await client.get_namespace_index(uri) for uri in
                     ("http://opcfoundation.org/UA/Machinery/", "http://opcfoundation.org/UA/DI/", "urn:rbcnc:opcua")}
            mi, di, ns = index.values()
            paths = {"Identification/Manufacturer": [(di, "Identification"), (di, "Manufacturer")],
                     "MachineryBuildingBlocks/MachineryItemState/CurrentState":
                         [(di, "MachineryBuildingBlocks"), (mi, "MachineryItemState"), (0, "CurrentState")],
                     "Job/State": [(ns, "Job"), (ns, "State")], "Results/LastPart/Ok": [(ns, "Results"),
                                                                                       (ns, "LastPart"), (ns, "Ok")]}
            found = {}
            for name, steps in paths.items():  # get_child: the TranslateBrowsePathsToNodeIds service
                node = await client.nodes.objects.get_child([ua.QualifiedName(browse, namespace) for namespace, browse
                                                             in [(mi, "Machines"), (ns, "jing2023"), *steps]])
                found[name] = (await node.read_browse_name()).Name == steps[-1][1]
            return found

    assert all(asyncio.run(by_namespaces()).values())
    assert types == {"Identification": ua.NodeId(1012, machinery),  # the companion NodeSets' own types
                     "MachineryBuildingBlocks/MachineryItemState": ua.NodeId(1002, machinery),
                     "MachineryBuildingBlocks/MachineryOperationMode": ua.NodeId(1008, machinery)}
    assert state == "NotExecuting"  # CurrentState's Id: the type's state of that name
    assert not any(name.startswith("<") for name in names), names
    assert found["Identification/Model"].Text.startswith("Four-roll CNC profile bending machine")
    assert found["Identification/SoftwareRevision"].startswith("rbcnc ")
    assert found["MachineryBuildingBlocks/MachineryItemState/CurrentState"].Text == "NotExecuting"
    assert found["MachineryBuildingBlocks/MachineryOperationMode/CurrentState"].Text == "None"  # simulated
    assert found["Job/State"] == "Ready" and found["Job/PartsDone"] == 0
    assert found["Monitoring/U/ActualPosition"] > 0  # the lower roll starts open (G28's state)
    assert arguments == ["Program"] and outputs == ["Accepted", "Reason"]
    assert ua.EventNotifier.SubscribeToEvents in notifier


def test_anonymous_reads_but_calls_and_writes_nothing(machine):
    from asyncua import ua
    from asyncua.ua.uaerrors import BadUserAccessDenied

    m = machine()

    async def main():
        async with connected(m.url) as client:
            for path in METHODS:
                with pytest.raises(BadUserAccessDenied):
                    await call(client, path, *(["z-frame.rbp"] if path.endswith("Start") else []))
            with pytest.raises(BadUserAccessDenied):
                await (await at(client, "Job/Program")).write_value(ua.Variant("z-frame.rbp", ua.VariantType.String))
            return await read(client, "Job/State")

    assert asyncio.run(main()) == "Ready"
    assert m.manager.current is None  # nothing started


def test_a_wrong_password_gets_no_session(machine):
    from asyncua.ua.uaerrors import BadUserAccessDenied

    m = machine()

    async def main():
        async with connected(m.url, USER, "not-the-password"):
            pass

    with pytest.raises(BadUserAccessDenied):
        asyncio.run(main())


def test_a_job_from_the_mes_start_bent_results_read_and_the_console_shows_it(machine):
    m = machine()

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            accepted = await call(client, "Job/Start", "z-frame.rbp")
            running = await read(client, "Job/State")
            shown = m.http.get("/run/state").json()  # one machine, one truth: the console shows the same run
            busy = await call(client, "Job/Start", "ring.rbp")
            await until(client, "Job/State", lambda state: state == "Ended")
            values = {path: await read(client, path) for path in PATHS if path.startswith(("Results", "Job"))}
            return accepted, running, shown, busy, values

    accepted, running, shown, busy, values = asyncio.run(main())
    assert accepted == [True, ""]
    assert running in ("Running", "Ended") and shown["program"] == "z-frame.rbp"
    assert busy[0] is False and "z-frame.rbp is running" in busy[1]
    assert values["Job/PartsDone"] == 1 and values["Job/Program"] == "z-frame.rbp"
    assert values["Job/Operation"] == values["Job/OperationCount"] > 0
    assert values["Results/LastPart/Program"] == "z-frame.rbp"
    record = m.manager.current.segments  # what the console's result page shows of the part
    assert values["Results/LastPart/TargetRadii"] == [s["target_radius"] for s in record]
    assert values["Results/LastPart/FormedRadii"] == pytest.approx([s["radius"] for s in record])
    assert values["Results/LastPart/Ok"] is all(s["ok"] for s in record)
    assert values["Results/LastPart/When"].year >= 2024


def test_a_part_started_in_the_console_shows_in_opc_ua(machine):
    m = machine()
    m.http.get("/")
    answer = post(m.http, "/programs/ring.rbp/run", {"on": "sim"})
    assert answer.status_code == 303, answer.text

    async def main():
        async with connected(m.url) as client:
            program = await until(client, "Job/Program", lambda name: name == "ring.rbp")
            await until(client, "Job/State", lambda state: state == "Ended")
            return program, await read(client, "Job/PartsDone")

    assert asyncio.run(main()) == ("ring.rbp", 1)
    assert wait_state(m.http, ("done",))["program"] == "ring.rbp"


def test_a_refused_start_changes_nothing_says_why_and_raises_an_event(machine):
    from asyncua import ua

    m = machine()

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            handler = Events()
            subscription = await client.create_subscription(50, handler)
            machine_object, _ = await machine_node(client)
            await subscription.subscribe_events(machine_object, ua.ObjectIds.BaseEventType)
            on_server = Events()  # a client's event view, on the Server object, sees them too
            await (await client.create_subscription(50, on_server)).subscribe_events()
            broken = await call(client, "Job/Start", "broken.rbp")
            missing = await call(client, "Job/Start", "../etc/passwd")
            for _ in range(100):
                if len(handler.seen) >= 2 and len(on_server.seen) >= 2:
                    break
                await asyncio.sleep(0.05)
            return broken, missing, handler.seen, await read(client, "Job/State"), on_server.seen

    broken, missing, seen, state, on_server = asyncio.run(main())
    assert [event.Message.Text for event in on_server] == [event.Message.Text for event in seen]
    assert broken[0] is False and "broken.rbp does not pass the checker (2 errors): it does not run" in broken[1]
    assert missing[0] is False and "not a program of the programs folder" in missing[1]
    assert state == "Ready" and m.manager.current is None
    messages = [event.Message.Text for event in seen]
    assert any("broken.rbp does not pass the checker" in text for text in messages), messages
    assert all(event.SourceName == "jing2023" for event in seen)


def test_values_come_by_subscription_at_least_twice_a_second_while_running(machine):
    import time

    m = machine(speedup=20.0)

    from asyncua import ua

    class Changes:
        def __init__(self):
            self.at = []
            self.events = []

        def datachange_notification(self, node, value, data):
            self.at.append((time.monotonic(), value))

        def event_notification(self, event):
            self.events.append(event)

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            handler = Changes()
            subscription = await client.create_subscription(100, handler)
            await subscription.subscribe_data_change(await at(client, "Monitoring/Z/ActualPosition"))
            await subscription.subscribe_events((await machine_node(client))[0], ua.ObjectIds.BaseEventType)
            await call(client, "Job/Start", "z-frame.rbp")
            began = time.monotonic()
            await asyncio.sleep(3.0)
            await call(client, "Job/Stop")
            state = await until(client, "Job/State", lambda state: state == "Stopped")
            for _ in range(40):
                if handler.events:
                    break
                await asyncio.sleep(0.05)
            return handler, began, state, await read(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState")

    handler, began, state, item = asyncio.run(main())
    changes = handler.at
    report = m.manager.current.report
    assert [event.Message.Text for event in handler.events] == [f"z-frame.rbp: {report}"]  # the console's words
    assert handler.events[0].Severity == 600
    moving = [when for when, _ in changes if when >= began + 0.5]  # after the clamp closes, Z feeds the profile
    assert len(moving) >= 5, changes
    gaps = [b - a for a, b in zip(moving, moving[1:])]
    assert max(gaps) <= 0.5, gaps
    assert state == "Stopped" and item.Text == "OutOfService"  # a stop not yet cleared


def test_users_file_keeps_a_salted_hash_private_and_refuses_what_others_may_write(tmp_path):
    from rbcnc.console import users

    path = str(tmp_path / "users")
    users.add("mes", "a-long-secret", path)
    users.add("line2", "a-long-secret", path)
    text = open(path).read()
    assert "a-long-secret" not in text
    hashes = users.load(path).hashes
    assert hashes["mes"] != hashes["line2"]  # a salt each
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    found = users.load(path)
    assert found.check("mes", "a-long-secret") and not found.check("mes", "a-long-secreT")
    assert not found.check("nobody", "a-long-secret")
    with pytest.raises(users.UsersError, match="at least 8"):
        users.add("short", "1234567", path)
    os.chmod(path, 0o666)
    with pytest.raises(users.UsersError, match="can be written by others"):
        users.load(path)


def test_off_loopback_it_needs_a_user_and_a_policy_other_than_none():
    from rbcnc.console.opcua import OpcUaSettings, exposure_problem
    from rbcnc.console.users import Users

    someone = Users("users", {"mes": "scrypt$..."})
    nobody = Users("users", {})
    assert exposure_problem(OpcUaSettings("127.0.0.1", policies=("none",)), nobody) is None
    assert "at least one user" in exposure_problem(OpcUaSettings("0.0.0.0", policies=("sign",)), nobody)
    assert "other than None" in exposure_problem(OpcUaSettings("10.0.0.5", policies=("none",)), someone)
    assert exposure_problem(OpcUaSettings("10.0.0.5", policies=("none", "encrypt")), someone) is None


@pytest.mark.slow
def test_the_certificate_is_made_once_kept_private_and_an_encrypted_session_calls_methods(machine, tmp_path):
    from pathlib import Path

    from asyncua.crypto.cert_gen import setup_self_signed_certificate
    from cryptography.x509.oid import ExtendedKeyUsageOID

    from rbcnc.files import private

    m = machine(policies=("sign", "encrypt"))
    where = private.folder("opcua")
    key, cert = os.path.join(where, "server-key.pem"), os.path.join(where, "server-cert.der")
    assert stat.S_IMODE(os.stat(key).st_mode) == 0o600 and stat.S_IMODE(os.stat(where).st_mode) == 0o700
    first = open(cert, "rb").read()
    m.close()
    again = machine(folder=m.folder, policies=("sign", "encrypt"))
    assert open(cert, "rb").read() == first  # made once, kept
    client_key, client_cert = tmp_path / "client-key.pem", tmp_path / "client-cert.der"
    asyncio.run(setup_self_signed_certificate(Path(client_key), Path(client_cert), "urn:rbcnc:test-client",
                                              "localhost", [ExtendedKeyUsageOID.CLIENT_AUTH], {"commonName": "test"}))

    async def main():
        security = f"Basic256Sha256,SignAndEncrypt,{client_cert},{client_key}"
        async with connected(again.url, USER, PASSWORD, security=security) as client:
            return await call(client, "Job/Start", "broken.rbp")

    accepted, reason = asyncio.run(main())
    assert accepted is False and "does not pass the checker" in reason

    async def plain():
        async with connected(again.url):
            pass

    with pytest.raises(Exception):  # noqa: B017 - no None policy offered: the plain channel is refused
        asyncio.run(plain())


@pytest.mark.slow
def test_stop_over_opc_ua_during_a_run_on_the_drives_leaves_them_stopped(machine, drives, tmp_path):
    from rbcnc.machine.link.cia402 import state_name

    sim = drives(speedup=20)
    m = machine(link=sim.url, speedup=1.0)

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            mode = await read(client, "MachineryBuildingBlocks/MachineryOperationMode/CurrentState")
            accepted = await call(client, "Job/Start", "z-frame.rbp")
            await until(client, "Job/Operation", lambda index: index >= 8)
            executing = await read(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState")
            await call(client, "Job/Stop")
            state = await until(client, "Job/State", lambda value: value in ("Stopped", "Faulted", "Ended"))
            return mode, accepted, executing, state

    mode, accepted, executing, state = asyncio.run(main())
    assert mode.Text == "Processing" and accepted == [True, ""] and executing.Text == "Executing"
    assert state == "Stopped", m.manager.current.report
    assert "stopped over OPC UA" in m.manager.current.report
    drives_now = sim.registers()
    assert all(state_name(axis["statusword"]) != "operation enabled" for axis in drives_now.values()), drives_now


@pytest.mark.slow
def test_a_start_the_drives_refuse_changes_nothing_and_says_why(machine, drives):
    sim = drives("--position", "X1=5", speedup=200)
    m = machine(link=sim.url)

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            await until(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState",
                        lambda value: value.Text == "NotExecuting")
            answer = await call(client, "Job/Start", "z-frame.rbp")
            return answer, await read(client, "Job/State"), await read(client, "Monitoring/X1/ActualPosition")

    (accepted, reason), state, x1 = asyncio.run(main())
    assert accepted is False and "refused to start, nothing was sent" in reason and "X1: stands at 5.000" in reason
    assert state == "Ready" and m.manager.current is None
    assert x1 == pytest.approx(5.0, abs=0.01)  # the idle drives as they report themselves


def test_the_mes_example_in_the_docs_bends_a_part(machine, tmp_path):
    import pathlib
    import re
    import subprocess
    import sys

    doc = (pathlib.Path(__file__).parent.parent / "docs" / "opcua.md").read_text()
    example = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    m = machine()
    assert "opc.tcp://127.0.0.1:4840/rbcnc" in example and PASSWORD in example and USER in example
    script = tmp_path / "mes.py"
    script.write_text(example.replace("opc.tcp://127.0.0.1:4840/rbcnc", m.url))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("z-frame.rbp Ended "), done.stdout
    assert m.manager.parts_done == 1


# ---------------------------------------------------------------------- the commands, as a user runs them
def _cli(*args, stdin=None, env=None, timeout=60):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "rbcnc.cli", *map(str, args)], input=stdin, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


@pytest.mark.slow
def test_opcua_user_adds_lists_and_removes_users_with_the_password_never_on_the_command_line(tmp_path):
    path = tmp_path / "users"
    added = _cli("opcua-user", "mes", "--users", path, "--password-stdin", stdin="a-long-secret\n")
    short = _cli("opcua-user", "line2", "--users", path, "--password-stdin", stdin="short\n")
    no_terminal = _cli("opcua-user", "line2", "--users", path, stdin="")
    listed = _cli("opcua-user", "--list", "--users", path)
    removed = _cli("opcua-user", "mes", "--remove", "--users", path)
    again = _cli("opcua-user", "mes", "--remove", "--users", path)
    assert added.returncode == 0 and f"added mes in {path}" in added.stderr
    assert short.returncode == 1 and "at least 8 characters" in short.stderr
    assert no_terminal.returncode == 2 and "--password-stdin" in no_terminal.stderr
    assert listed.stdout.split() == ["mes"]
    assert removed.returncode == 0 and again.returncode == 1 and "'mes' is not a user" in again.stderr
    assert all("Traceback" not in done.stderr for done in (added, short, no_terminal, listed, removed, again))


@pytest.mark.slow
def test_off_loopback_the_command_refuses_to_start_without_a_user_or_with_only_none(tmp_path):
    from rbcnc.console import users

    lonely = _cli("opcua", "--host", "0.0.0.0", "--port", 1, "--programs", tmp_path,
                  "--opcua-users", tmp_path / "nobody")
    users.add("mes", "a-long-secret", str(tmp_path / "users"))
    plain = _cli("opcua", "--host", "0.0.0.0", "--port", 1, "--programs", tmp_path, "--opcua-users",
                 tmp_path / "users", "--opcua-security", "none")
    assert lonely.returncode == 1 and "needs at least one user" in lonely.stderr and "rbcnc opcua-user" in lonely.stderr
    assert plain.returncode == 1 and "a security policy other than None" in plain.stderr
    assert "Traceback" not in lonely.stderr + plain.stderr


@pytest.mark.slow
def test_serve_with_opcua_answers_both_and_a_signal_ends_it(tmp_path):
    import signal
    import subprocess
    import sys

    from .linkkit import free_port

    folder = shop_folder(tmp_path)
    port, opc = free_port(), free_port()
    proc = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "serve", "--programs", folder, "--port", str(port),
                             "--opcua", str(opc), "--opcua-security", "none"], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    try:
        first, second = proc.stderr.readline(), proc.stderr.readline()
        assert f"OPC UA listening on opc.tcp://127.0.0.1:{opc}/rbcnc" in first, first
        assert f"rbcnc console on http://127.0.0.1:{port}/" in second, second

        async def main():
            async with connected(f"opc.tcp://127.0.0.1:{opc}/rbcnc") as client:
                return await read(client, "Job/State"), await read(client, "Identification/SoftwareRevision")

        assert asyncio.run(main())[0] == "Ready"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == -signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_a_job_from_the_mes_on_the_drives_start_bent_results_read(machine, drives):
    sim = drives(speedup=500)
    m = machine(link=sim.url)

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            accepted = await call(client, "Job/Start", "z-frame.rbp")
            await until(client, "Job/State", lambda state: state in ("Ended", "Stopped", "Faulted"), timeout=120)
            values = {path: await read(client, path) for path in PATHS if path.startswith(("Results", "Job"))}
            return accepted, values

    accepted, values = asyncio.run(main())
    assert accepted == [True, ""]
    assert values["Job/State"] == "Ended", m.manager.current.report
    assert values["Job/PartsDone"] == 1 and values["Results/LastPart/Program"] == "z-frame.rbp"
    targets, formed = values["Results/LastPart/TargetRadii"], values["Results/LastPart/FormedRadii"]
    assert targets == [1000.0, 1000.0, 1000.0]  # the Z-frame's pre-bends and its roll, R1000
    assert all(800 < radius < 1200 for radius in formed), formed  # the part the drives' own readings bent
    assert values["Results/LastPart/Ok"] is all(abs(r / 1000 - 1) <= 0.005 for r in formed)  # TOLERANCE 0.5


@pytest.mark.slow
def test_a_run_from_a_terminal_shows_in_opc_ua_and_its_stop_takes_its_own_stop_path(machine, drives, tmp_path):
    import subprocess
    import sys

    from rbcnc.machine.link.cia402 import state_name

    sim = drives(speedup=5)
    m = machine(link=sim.url)
    program = m.folder / "z-frame.rbp"
    terminal = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "run", str(program), "--link", sim.url],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        async def main():
            async with connected(m.url, USER, PASSWORD) as client:
                state = await until(client, "Job/State", lambda value: value == "Running", timeout=30)
                program_shown = await read(client, "Job/Program")
                item = await read(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState")
                busy = await call(client, "Job/Start", "ring.rbp")  # the drives are another master's now
                await call(client, "Job/Stop")
                after = await until(client, "Job/State", lambda value: value != "Running", timeout=30)
                return state, program_shown, item, busy, after

        state, shown, item, busy, after = asyncio.run(main())
        code = terminal.wait(30)
    finally:
        if terminal.poll() is None:
            terminal.kill()
    assert (state, shown, item.Text) == ("Running", "z-frame.rbp", "Executing")
    assert busy[0] is False and m.manager.current is None
    assert after == "Stopped" and code not in (0, None), terminal.stderr.read()[-800:]
    drives_now = sim.registers()
    assert all(state_name(axis["statusword"]) != "operation enabled" for axis in drives_now.values()), drives_now


def test_an_m0_holds_the_job_and_continue_over_opc_ua_goes_on(machine, tmp_path):
    from asyncua.ua.uaerrors import BadInvalidState

    m = machine(folder=shop_folder(tmp_path, with_m0=True))

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            with pytest.raises(BadInvalidState):  # nothing holds at an M0
                await call(client, "Job/Continue")
            accepted = await call(client, "Job/Start", "z-frame-m0.rbp")
            held = await until(client, "Job/State", lambda state: state == "Held")
            line = await read(client, "Job/Line")
            item = await read(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState")
            await call(client, "Job/Continue")
            ended = await until(client, "Job/State", lambda state: state == "Ended")
            return accepted, held, line, item, ended

    accepted, held, line, item, ended = asyncio.run(main())
    assert accepted == [True, ""] and held == "Held" and ended == "Ended"
    assert m.folder.joinpath("z-frame-m0.rbp").read_text().splitlines()[line - 1].startswith("N25 M0")
    assert item.Text == "Executing"  # held at an M0, the machine is still executing its job


@pytest.mark.slow
def test_a_drive_fault_during_a_run_faults_the_job_and_raises_a_fault_event(machine, drives):
    from asyncua import ua

    sim = drives("--fault", "X2:2:0x7500", speedup=200)
    m = machine(link=sim.url)

    async def main():
        async with connected(m.url, USER, PASSWORD) as client:
            handler = Events()
            subscription = await client.create_subscription(50, handler)
            await subscription.subscribe_events((await machine_node(client))[0], ua.ObjectIds.BaseEventType)
            accepted = await call(client, "Job/Start", "z-frame.rbp")
            state = await until(client, "Job/State", lambda value: value in ("Faulted", "Stopped", "Ended"), 60)
            item = await read(client, "MachineryBuildingBlocks/MachineryItemState/CurrentState")
            for _ in range(40):
                if handler.seen:
                    break
                await asyncio.sleep(0.05)
            return accepted, state, item, handler.seen

    accepted, state, item, seen = asyncio.run(main())
    assert accepted == [True, ""] and state == "Faulted" and item.Text == "OutOfService"
    assert seen and seen[0].Severity == 800 and "X2 faulted" in seen[0].Message.Text, [e.Message.Text for e in seen]
