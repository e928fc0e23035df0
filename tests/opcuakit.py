"""The OPC UA server for the tests: beside an in-process console, and asyncua's client to talk to it."""

import asyncio
import contextlib
import threading

from .consolekit import client as console_client
from .linkkit import free_port

NAMESPACE = "urn:rbcnc:opcua"
USER, PASSWORD = "mes", "a-long-secret"
PATHS = {  # every browse path of the address space (from the machine), and the type its value reads as
    "Identification/Manufacturer": "LocalizedText", "Identification/Model": "LocalizedText",
    "Identification/SerialNumber": "String", "Identification/SoftwareRevision": "String",
    "MachineryBuildingBlocks/MachineryItemState/CurrentState": "LocalizedText",
    "MachineryBuildingBlocks/MachineryOperationMode/CurrentState": "LocalizedText",
    **{f"Monitoring/{axis}/{name}": "Double" for axis in ("Z", "X1", "X2", "U", "P")
       for name in ("ActualPosition", "Force")},
    "Job/Program": "String", "Job/State": "String", "Job/Operation": "UInt32", "Job/OperationCount": "UInt32",
    "Job/Line": "UInt32", "Job/PartsDone": "UInt32",
    "Results/LastPart/Program": "String", "Results/LastPart/When": "DateTime", "Results/LastPart/Ok": "Boolean",
    "Results/LastPart/TargetRadii": "Double", "Results/LastPart/FormedRadii": "Double",
}
METHODS = ("Job/Start", "Job/Stop", "Job/Continue")


class Machine:
    """A console (Starlette's TestClient) and its OPC UA server on a free loopback port, over one run."""

    def __init__(self, folder, tmp_path, link=None, users=((USER, PASSWORD),), policies=("none",), speedup=1000.0,
                 host="127.0.0.1"):
        from rbcnc.console import users as users_file
        from rbcnc.console.opcua import MachineServer, OpcUaSettings, serve_in_thread, wait_ready

        self.folder = folder
        self.closed = False
        self.users_path = str(tmp_path / "opcua-users")
        for name, password in users:
            users_file.add(name, password, self.users_path)
        self.http, self.settings = console_client(folder, link=link, speedup=speedup)
        self.http.__enter__()
        app = self.http.app
        self.manager = app.state.manager
        self.port = free_port()
        self.server = MachineServer(self.manager, app.state.folder, link,
                                    OpcUaSettings(host, self.port, tuple(policies), self.users_path),
                                    users_file.load(self.users_path))
        ready, errors = threading.Event(), []
        self.thread, self._stop = serve_in_thread(self.server, ready, errors)
        wait_ready(ready, errors)
        self.url = f"opc.tcp://127.0.0.1:{self.port}/rbcnc"

    def close(self):
        if self.closed:
            return
        self.closed = True
        self._stop()
        self.thread.join(10)
        self.manager.shutdown("the test ended")
        self.http.__exit__(None, None, None)


class Events:
    """A subscription's handler that keeps the events it is given."""

    def __init__(self):
        self.seen = []

    def event_notification(self, event):
        self.seen.append(event)


@contextlib.asynccontextmanager
async def connected(url, user=None, password=None, security=None):
    from asyncua import Client

    client = Client(url, timeout=10)
    if user is not None:
        client.set_user(user)
        client.set_password(password)
    if security is not None:
        await client.set_security_string(security)
    async with client:
        yield client


async def child(node, name):
    """The child of ``node`` whose browse name is ``name``, in whichever namespace (as a client follows a
    browse path by its names)."""
    for found in await node.get_children():
        if (await found.read_browse_name()).Name == name:
            return found
    raise AssertionError(f"no {name} under {node}")


async def machine_node(client, name="jing2023"):
    ns = await client.get_namespace_index(NAMESPACE)
    return await child(await child(client.nodes.objects, "Machines"), name), ns


async def at(client, path):
    node, _ = await machine_node(client)
    for part in path.split("/"):
        node = await child(node, part)
    return node


async def read(client, path):
    return await (await at(client, path)).read_value()


async def call(client, path, *args):
    node = await at(client, path)
    parent = await node.get_parent()
    return await parent.call_method(node, *args)


async def until(client, path, wanted, timeout=30.0):
    """The value at ``path`` once ``wanted(value)`` holds (polled; AssertionError after ``timeout``)."""
    deadline = asyncio.get_running_loop().time() + timeout
    while True:
        value = await read(client, path)
        if wanted(value):
            return value
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError(f"{path} is still {value!r}")
        await asyncio.sleep(0.05)
