"""Benchmark: what the OPC UA server adds to a run on the drives, per operation.

Starts `rbcnc drive-sim --speedup K` (K = 1000 by default) in a subprocess and
runs a 200-move program on it through the console's run manager (the path a
console or OPC UA start takes), timed from the run's start to its end, in
rounds: without an OPC UA server, and with one serving the same run to a
client subscribed to every value of the address space at a 100 ms publishing
interval (the server reads the run ten times a second and writes what changed;
its client is a real asyncua client in a thread of its own).  Prints the wall
time per operation of each, the median over the rounds, and the difference:
what OPC UA costs a run (target <= 1 ms an operation).

Then Stop under load: the Z-frame started over OPC UA on a drive-sim at ×5
(with ``--log``), eight anonymous clients reading every value as fast as the
server answers, and Stop called over OPC UA in the middle of a feed: the
call's round trip, and the time from the call to the last quick stop the
drive-sim logged (its own clock), over several stops.

Run: python bench/opcua_cost.py [--speedup K] [--moves N] [--rounds N] [--stops N]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import pathlib
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

VALUES = ["Identification/Model", "MachineryBuildingBlocks/MachineryItemState/CurrentState", "Job/Program",
          "Job/State", "Job/Operation", "Job/OperationCount", "Job/Line", "Job/PartsDone",
          "Results/LastPart/Ok", "Results/LastPart/FormedRadii",
          *[f"Monitoring/{axis}/{name}" for axis in ("Z", "X1", "X2", "U", "P") for name in ("ActualPosition", "Force")]]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--speedup", type=float, default=1000.0)
    parser.add_argument("--moves", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--stops", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("RBCNC_CONFIG", tempfile.mkdtemp(prefix="rbcnc-bench-config-"))
    folder = pathlib.Path(tempfile.mkdtemp())
    lines = ["M10 P5", "F3000"]
    for i in range(args.moves - 1):
        lines.append(f"G1 Z{(i % 2) * 40 - 20} X1={(i % 5) * 0.5:.1f}" if i % 3 else f"G0 Z{(i % 2) * 30} X2={(i % 4) * 0.5:.1f}")
    (folder / "moves.rbp").write_text("\n".join(lines) + "\nG28\nM30\n")  # ends where it starts: rounds follow
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    sim = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(port), "--speedup",
                            str(args.speedup)], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        assert "listening" in sim.stderr.readline()
        threading.Thread(target=sim.stderr.read, daemon=True).start()
        url = f"modbus://127.0.0.1:{port}"
        times: dict[str, list[float]] = {"without OPC UA": [], "with OPC UA and a client subscribed to every value": []}
        notifications: list[int] = []
        for _ in range(args.rounds):
            for name in list(times):
                ops, seconds, notified = one_run(folder, url, with_opcua=name != "without OPC UA")
                times[name].append(seconds / ops)
                if notified is not None:
                    notifications.append(notified)
        print(f"a {ops}-operation run on drive-sim --speedup {args.speedup:g} through the run manager, "
              f"{args.rounds} rounds, wall time per operation (median, spread)")
        medians = {}
        for name, values in times.items():
            medians[name] = statistics.median(values)
            print(f"  {name}: {medians[name] * 1000:.3f} ms  ({min(values) * 1000:.3f} - {max(values) * 1000:.3f})")
        without, with_it = medians.values()
        print(f"  OPC UA adds {(with_it - without) * 1000:+.3f} ms an operation (target <= 1 ms); the client got "
              f"{statistics.median(notifications):.0f} data changes a run")
    finally:
        sim.kill()
        sim.wait()
    if args.stops > 0:
        found = [stop_under_load() for _ in range(args.stops)]
        calls, stops = [f[0] for f in found], [f[1] for f in found]
        print(f"Stop over OPC UA with 8 clients reading every value as fast as they can, {len(found)} stops: "
              f"answered in {statistics.median(calls) * 1000:.1f} ms median ({max(calls) * 1000:.1f} worst), the last "
              f"quick stop {statistics.median(stops) * 1000:.1f} ms after the call ({max(stops) * 1000:.1f} worst)")


def stop_under_load() -> tuple[float, float]:
    """(Stop's round trip, the call to the drive-sim's last quick stop), seconds."""
    import json
    import shutil

    from asyncua import Client

    from rbcnc.console import users
    from rbcnc.console.app import machine_for
    from rbcnc.console.opcua import MachineServer, OpcUaSettings, serve_in_thread, wait_ready
    from rbcnc.console.server import settings_for

    folder = pathlib.Path(tempfile.mkdtemp())
    shutil.copy(ROOT / "programs" / "z-frame.rbp", folder / "z-frame.rbp")
    users.add("mes", "a-long-secret", str(folder / "users"))
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    log = folder / "sim.log"
    sim = subprocess.Popen([sys.executable, "-m", "rbcnc.cli", "drive-sim", "--port", str(port), "--speedup", "5",
                            "--log", str(log)], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        assert "listening" in sim.stderr.readline()
        threading.Thread(target=sim.stderr.read, daemon=True).start()
        url = f"modbus://127.0.0.1:{port}"
        settings = settings_for("127.0.0.1", 1, str(folder), None, url, None, "plant", 1.0)
        programs, manager = machine_for(settings)
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            opc = sock.getsockname()[1]
        server = MachineServer(manager, programs, url, OpcUaSettings("127.0.0.1", opc, ("none",)),
                               users.load(str(folder / "users")))
        ready, errors = threading.Event(), list[BaseException]()
        thread, stop = serve_in_thread(server, ready, errors)
        wait_ready(ready, errors)
        endpoint = f"opc.tcp://127.0.0.1:{opc}/rbcnc"

        async def nodes_of(client):
            ns = await client.get_namespace_index("urn:rbcnc:opcua")
            machine = await named(await named(client.nodes.objects, "Machines"), "jing2023")
            return ns, machine, await value_nodes(client)

        async def reader(done: asyncio.Event) -> None:
            async with Client(endpoint) as client:
                _, _, nodes = await nodes_of(client)
                while not done.is_set():
                    await client.read_values(nodes)

        async def main() -> tuple[float, float]:
            done = asyncio.Event()
            readers = [asyncio.ensure_future(reader(done)) for _ in range(8)]
            client = Client(endpoint)
            client.set_user("mes")
            client.set_password("a-long-secret")
            async with client:
                ns, machine, _ = await nodes_of(client)
                job = await machine.get_child([f"{ns}:Job"])
                accepted, why = await job.call_method(f"{ns}:Start", "z-frame.rbp")
                assert accepted, why
                while manager.current.link is None or manager.current.link.op is None \
                        or manager.current.link.op.kind != "feed" or (manager.current.link.index or 0) < 6:
                    await asyncio.sleep(0.005)
                await asyncio.sleep(0.05)
                called = time.time()
                await job.call_method(f"{ns}:Stop")
                answered = time.time() - called
            done.set()
            await asyncio.gather(*readers, return_exceptions=True)
            manager.current.thread.join(30)
            stops = [json.loads(line)["t"] for line in log.read_text().splitlines()
                     if '"quick stop"' in line and json.loads(line)["t"] >= called]
            assert len(stops) == 5, stops
            return answered, max(stops) - called

        try:
            return asyncio.run(main())
        finally:
            stop()
            thread.join(10)
    finally:
        sim.kill()
        sim.wait()


def one_run(folder: pathlib.Path, url: str, with_opcua: bool) -> tuple[int, float, int | None]:
    from rbcnc.console.app import machine_for
    from rbcnc.console.opcua import MachineServer, OpcUaSettings, serve_in_thread, wait_ready
    from rbcnc.console.server import settings_for
    from rbcnc.console.users import Users

    settings = settings_for("127.0.0.1", 1, str(folder), None, url, None, "plant", 1.0)
    programs, manager = machine_for(settings)
    server = client = None
    counter: list[int] = [0]
    if with_opcua:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        server = MachineServer(manager, programs, url, OpcUaSettings("127.0.0.1", port, ("none",)), Users("-", {}))
        ready, errors = threading.Event(), list[BaseException]()
        thread, stop = serve_in_thread(server, ready, errors)
        wait_ready(ready, errors)
        subscribed = threading.Event()
        client = threading.Thread(target=subscribe, args=(f"opc.tcp://127.0.0.1:{port}/rbcnc", counter, subscribed),
                                  daemon=True)
        client.start()
        subscribed.wait(30)
    checked = programs.check("moves.rbp")
    run = manager.start_checked("moves.rbp", str(folder / "moves.rbp"), checked, url, True)
    run.thread.join()
    assert run.state == "done", run.report
    seconds = (run.finished or time.time()) - run.started
    if server is not None:
        counter.append(-1)  # the client stops
        client.join(10)
        stop()
        thread.join(10)
    return run.total, seconds, counter[0] if with_opcua else None


async def named(node, name: str):
    """The child of ``node`` of that browse name, in whichever namespace (a browse path by its names)."""
    for child in await node.get_children():
        if (await child.read_browse_name()).Name == name:
            return child
    raise LookupError(name)


async def value_nodes(client) -> list:
    machine = await named(await named(client.nodes.objects, "Machines"), "jing2023")
    nodes = []
    for path in VALUES:
        node = machine
        for part in path.split("/"):
            node = await named(node, part)
        nodes.append(node)
    return nodes


def subscribe(url: str, counter: list[int], subscribed: threading.Event) -> None:
    from asyncua import Client

    class Count:
        def datachange_notification(self, node, value, data):
            counter[0] += 1

    async def main() -> None:
        async with Client(url) as client:
            nodes = await value_nodes(client)
            subscription = await client.create_subscription(100, Count())
            await subscription.subscribe_data_change(nodes)
            subscribed.set()
            while counter[-1] != -1:
                await asyncio.sleep(0.05)

    asyncio.run(main())


if __name__ == "__main__":
    main()
