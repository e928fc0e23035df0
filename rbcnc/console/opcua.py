"""The machine on the shop's network: an OPC UA server (asyncua) over the console's one run.

An MES, a SCADA or a dashboard reads the machine and gives it jobs over OPC
UA.  The server shows the run the console's :class:`RunManager` holds — the
same object the console's pages read — so a part started from either shows
in both, and Start and Stop go through the manager's one start path and the
link's one stop path.  The address space loads the OPC Foundation's DI and
Machinery NodeSets (shipped under their MIT licence: nodesets/NOTICE.md) and
uses their types for the machine's identification and its two state
machines; what they do not define (the axes, the job, the results) is in
rbcnc's own namespace (``NAMESPACE``) with the spec's browse names.
docs/opcua.md lists every node.

The values are read from the run on the server's own event loop ten times a
second and written only when they change; Stop is answered on that loop at
once (it sets the link's stop request, nothing more), while a Start's check
runs in a thread of its own.  Anonymous sessions browse, read and subscribe;
only a user of the users file (``users.py``) calls a method, and nobody
writes.  The server's key and certificate are made on first start in the
private folder (``files/private.py``).
"""

from __future__ import annotations

import asyncio
import datetime
import math
import os
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from .folder import NotInFolder, ProgramFolder
from .security import is_loopback
from .session import ConsoleRun, Notice, Refused, RunManager
from .users import Users

NAMESPACE = "urn:rbcnc:opcua"
DI = "http://opcfoundation.org/UA/DI/"
MACHINERY = "http://opcfoundation.org/UA/Machinery/"
MACHINES = 1001  # Machinery's Machines folder (its NodeSet's numeric ids)
MACHINE_IDENTIFICATION = 1012  # MachineIdentificationType
ITEM_STATE_MACHINE = 1002  # MachineryItemState_StateMachineType
OPERATION_MODE_MACHINE = 1008  # MachineryOperationModeStateMachineType
PATH = "rbcnc"  # opc.tcp://HOST:PORT/rbcnc
UPDATE = 0.1  # s between reads of the run: subscriptions see a change within this
PROBE = 1.0  # s between reads of idle drives (positions, faults, whether they answer)
POLICIES = ("none", "sign", "encrypt")  # None, Basic256Sha256 Sign, Basic256Sha256 SignAndEncrypt
AXES_SHOWN = ("Z", "X1", "X2", "U", "P")
JOB_STATES = {"starting": "Running", "running": "Running", "stopping": "Running", "m0": "Held", "measure": "Held",
              "stopped": "Stopped", "done": "Ended", "failed": "Faulted"}


class OpcUaRefused(RuntimeError):
    """The server will not start as asked (the message says why and what to do)."""


@dataclass
class OpcUaSettings:
    host: str = "127.0.0.1"
    port: int = 4840
    policies: tuple[str, ...] = POLICIES
    users: str | None = None  # the users file (default: the private folder's)
    machine: str | None = None  # the machine profile (default: rbcnc's default machine)


def exposure_problem(settings: OpcUaSettings, users: Users) -> str | None:
    """Why the server must not listen as asked (None: it may): off loopback it needs a user and a policy
    other than None, as the console needs its token."""
    unknown = [policy for policy in settings.policies if policy not in POLICIES]
    if unknown or not settings.policies:
        return f"unknown security policy {', '.join(unknown) or '(none given)'}: choose from {', '.join(POLICIES)}"
    if is_loopback(settings.host):
        return None
    if not users.hashes:
        return (f"OPC UA on {settings.host} (off loopback) needs at least one user: add one with "
                f"rbcnc opcua-user NAME{'' if settings.users is None else ' --users ' + settings.users}")
    if set(settings.policies) <= {"none"}:
        return (f"OPC UA on {settings.host} (off loopback) needs a security policy other than None: "
                "--opcua-security sign,encrypt")
    return None


@dataclass
class _Shown:
    """The nodes the server writes, and what they last held (a value is written only when it changed)."""

    nodes: dict[str, Any] = field(default_factory=dict)
    types: dict[str, Any] = field(default_factory=dict)
    values: dict[str, Any] = field(default_factory=dict)


class MachineServer:
    """The OPC UA server of one machine, over ``manager`` (the console's run) and ``folder`` (its programs)."""

    def __init__(self, manager: RunManager, folder: ProgramFolder, link: str | None, settings: OpcUaSettings,
                 users: Users, say=None) -> None:
        from rbcnc.machine import DEFAULT_MACHINE
        from rbcnc.machine.profile import load_profile

        self.manager = manager
        self.folder = folder
        self.link = link
        self.settings = settings
        self.users = users
        self.say = say or (lambda text: None)
        from rbcnc.machine.safety import Monitor

        self.profile = load_profile(settings.machine or DEFAULT_MACHINE)
        self.at_rest = dict(Monitor(self.profile).position)  # the machine's start state: shown before any run
        self.shown = _Shown()
        self.server: Any = None
        self.events: Any = None
        self.notices: asyncio.Queue[Notice] | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.drives: dict[str, Any] | None = None  # the idle drives' last reading (None: not read, or no answer)
        self.drives_answer = link is None  # the simulated machine is always there
        self.verified: dict[tuple[str, str], bool] = {}  # (name, password digest) -> a check that passed
        self.foreign: Foreign | None = None  # a run of a program of the folder from a terminal, on these drives
        self.states: dict[str, tuple[dict[str, Any], Any]] = {}  # state machine -> (its type's states, CurrentState/Id)
        self.ns = 0
        self.url = f"opc.tcp://{_shown_host(settings.host)}:{settings.port}/{PATH}"

    # ------------------------------------------------------------------ the server
    async def start(self) -> None:
        from asyncua import Server, ua

        problem = exposure_problem(self.settings, self.users)
        if problem:
            raise OpcUaRefused(problem)
        import logging

        logging.getLogger("asyncua").setLevel(logging.ERROR)  # its chatter (session timeouts, …) is not the operator's
        self.loop = asyncio.get_running_loop()
        self.notices = asyncio.Queue()
        server = Server(user_manager=_user_manager(self))
        await server.init()
        server.set_endpoint(self.url)
        server.set_server_name(f"rbcnc {self.profile.name}")
        await server.set_application_uri(f"urn:rbcnc:{self.profile.name}")
        wanted = {"none": ua.SecurityPolicyType.NoSecurity,
                  "sign": ua.SecurityPolicyType.Basic256Sha256_Sign,
                  "encrypt": ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt}
        rules: Any = _rules()  # (asyncua's annotation names its own ruleset class; the interface is the base's)
        server.set_security_policy([wanted[policy] for policy in self.settings.policies], permission_ruleset=rules)
        server.set_identity_tokens([ua.AnonymousIdentityToken, ua.UserNameIdentityToken])
        if set(self.settings.policies) - {"none"}:
            key, cert = await _certificate(self.settings.host, f"urn:rbcnc:{self.profile.name}")
            await server.load_certificate(cert)
            await server.load_private_key(key)
        await self._build(server)
        await server.start()
        self.server = server
        self.manager.listeners.append(self._heard)

    async def stop(self) -> None:
        if self._heard in self.manager.listeners:
            self.manager.listeners.remove(self._heard)
        if self.server is not None:
            await self.server.stop()
            self.server = None

    async def run(self, ended: asyncio.Event) -> None:
        """Keep the values and the events up to date until ``ended`` is set."""
        probe = asyncio.ensure_future(self._probe_drives()) if self.link is not None else None
        try:
            while not ended.is_set():
                try:
                    await self._update()
                    await self._raise_events()
                except Exception as exc:  # noqa: BLE001 - a value that could not be shown never ends the server
                    self.say(f"OPC UA: a value could not be updated: {type(exc).__name__}: {exc}")
                try:
                    await asyncio.wait_for(ended.wait(), UPDATE)
                except TimeoutError:
                    pass
        finally:
            if probe is not None:
                probe.cancel()

    # ------------------------------------------------------------------ the address space
    async def _build(self, server) -> None:
        """The address space: the OPC Foundation's DI and Machinery NodeSets loaded (nodesets/NOTICE.md), the
        machine under Machinery's ``Machines`` with its Identification (MachineIdentificationType), its
        MachineryItemState and MachineryOperationMode (Machinery's state machines), and rbcnc's own Monitoring,
        Job and Results beside them."""
        from asyncua import ua

        from rbcnc import __version__
        from rbcnc.files.packaged import folder

        nodesets = folder("rbcnc.console", "nodesets")
        for name in ("Opc.Ua.Di.NodeSet2.xml", "Opc.Ua.Machinery.NodeSet2.xml"):
            await server.import_xml(os.path.join(nodesets, name))
        di = await server.get_namespace_index(DI)
        mi = await server.get_namespace_index(MACHINERY)
        ns = await server.register_namespace(NAMESPACE)
        self.ns = ns
        machines = server.get_node(_node(MACHINES, mi))
        name = self.profile.name
        machine = await machines.add_object(self._id(ns, ""), ua.QualifiedName(name, ns))
        self.machine_node = machine
        said = self.profile.identification or {}
        identification = await machine.add_object(self._id(ns, "Identification"), ua.QualifiedName("Identification", di),
                                                  objecttype=_node(MACHINE_IDENTIFICATION, mi))
        for placeholder in await identification.get_children():  # a type's <placeholders> are not instances
            if (await placeholder.read_browse_name()).Name.startswith("<"):
                await server.delete_nodes([placeholder], recursive=True)
        for child, value in (("Manufacturer", ua.LocalizedText(said.get("manufacturer", ""))),
                             ("Model", ua.LocalizedText(said.get("model", self.profile.description))),
                             ("SerialNumber", said.get("serial_number", "")),
                             ("SoftwareRevision", f"rbcnc {__version__}")):
            node = await identification.get_child([ua.QualifiedName(child, di)])
            kind = ua.VariantType.LocalizedText if isinstance(value, ua.LocalizedText) else ua.VariantType.String
            await node.write_value(ua.DataValue(ua.Variant(value, kind)))
        blocks = await machine.add_folder(self._id(ns, "MachineryBuildingBlocks"),
                                          ua.QualifiedName("MachineryBuildingBlocks", di))
        for key, browse, machine_type, first in (("item_state", "MachineryItemState", ITEM_STATE_MACHINE, "NotAvailable"),
                                         ("operation_mode", "MachineryOperationMode", OPERATION_MODE_MACHINE,
                                          "None" if self.link is None else "Processing")):
            state_machine = await blocks.add_object(self._id(ns, f"MachineryBuildingBlocks.{browse}"),
                                                    ua.QualifiedName(browse, mi), objecttype=_node(machine_type, mi))
            await machine.add_reference(state_machine, _node(ua.ObjectIds.HasAddIn, 0))
            current = await state_machine.get_child(["0:CurrentState"])
            self.states[key] = ({(await state.read_browse_name()).Name: state.nodeid
                                 for state in await server.get_node(_node(machine_type, mi)).get_children()},
                                await current.get_child(["0:Id"]))
            self.shown.nodes[key] = current
            self.shown.types[key] = (ua.VariantType.LocalizedText, False)
            self.shown.values[key] = None
            await self._write_state(key, first)
        monitoring = await machine.add_object(self._id(ns, "Monitoring"), ua.QualifiedName("Monitoring", ns))
        for axis in AXES_SHOWN:
            node = await monitoring.add_object(self._id(ns, f"Monitoring.{axis}"), ua.QualifiedName(axis, ns))
            await self._variable(ns, node, f"Monitoring.{axis}", "ActualPosition", f"position.{axis}", 0.0,
                                 ua.VariantType.Double)
            await self._variable(ns, node, f"Monitoring.{axis}", "Force", f"force.{axis}", math.nan,
                                 ua.VariantType.Double)
        job = await machine.add_object(self._id(ns, "Job"), ua.QualifiedName("Job", ns))
        await self._variable(ns, job, "Job", "Program", "program", "", ua.VariantType.String)
        await self._variable(ns, job, "Job", "State", "job_state", "Ready", ua.VariantType.String)
        for browse, key in (("Operation", "operation"), ("OperationCount", "operations"), ("Line", "line"),
                            ("PartsDone", "parts")):
            await self._variable(ns, job, "Job", browse, key, 0, ua.VariantType.UInt32)
        program = _argument("Program", ua.ObjectIds.String, "a program of the console's programs folder, by name")
        accepted = _argument("Accepted", ua.ObjectIds.Boolean, "the part was started")
        reason = _argument("Reason", ua.ObjectIds.String, "why not (empty when started)")
        await job.add_method(self._id(ns, "Job.Start"), ua.QualifiedName("Start", ns), self._start, [program],
                             [accepted, reason])
        await job.add_method(self._id(ns, "Job.Stop"), ua.QualifiedName("Stop", ns), self._stop, [], [])
        await job.add_method(self._id(ns, "Job.Continue"), ua.QualifiedName("Continue", ns), self._continue, [], [])
        results = await machine.add_object(self._id(ns, "Results"), ua.QualifiedName("Results", ns))
        last = await results.add_object(self._id(ns, "Results.LastPart"), ua.QualifiedName("LastPart", ns))
        where = "Results.LastPart"
        await self._variable(ns, last, where, "Program", "last.program", "", ua.VariantType.String)
        await self._variable(ns, last, where, "When", "last.when", datetime.datetime(1601, 1, 1, tzinfo=datetime.UTC),
                             ua.VariantType.DateTime)
        await self._variable(ns, last, where, "Ok", "last.ok", False, ua.VariantType.Boolean)
        await self._variable(ns, last, where, "TargetRadii", "last.targets", [], ua.VariantType.Double, array=True)
        await self._variable(ns, last, where, "FormedRadii", "last.formed", [], ua.VariantType.Double, array=True)
        # raised on the machine object and, as a server reports what its notifiers report, on the Server object
        # (where a client's event view subscribes by default)
        self.events = [await server.get_event_generator(ua.ObjectIds.BaseEventType, machine),
                       await server.get_event_generator(ua.ObjectIds.BaseEventType, ua.ObjectIds.Server)]
        for generator in self.events:
            generator.event.SourceNode = machine.nodeid

    def _id(self, ns: int, path: str):
        """A stable NodeId: the machine's name and the node's path (a client may keep it between sessions)."""

        return _node(f"{self.profile.name}.{path}" if path else self.profile.name, ns)

    async def _variable(self, ns: int, parent, where: str, name: str, key: str, value: Any, kind: Any,
                        array: bool = False) -> None:
        from asyncua import ua

        node = await parent.add_variable(self._id(ns, f"{where}.{name}"), ua.QualifiedName(name, ns),
                                         ua.Variant(value, kind, is_array=array) if array else value, kind)
        if array:
            await node.write_value_rank(1)
            await node.write_array_dimensions([0])
        self.shown.nodes[key] = node
        self.shown.types[key] = (kind, array)
        self.shown.values[key] = value

    async def _write_state(self, key: str, state: str) -> None:
        """A state machine's CurrentState (its text, and its Id: the type's state of that name)."""
        from asyncua import ua

        states, id_node = self.states[key]
        self.shown.values[key] = state
        await self.shown.nodes[key].write_value(ua.DataValue(ua.Variant(ua.LocalizedText(state),
                                                                         ua.VariantType.LocalizedText)))
        if state in states:
            await id_node.write_value(ua.DataValue(ua.Variant(states[state], ua.VariantType.NodeId)))

    # ------------------------------------------------------------------ values
    def values(self) -> dict[str, Any]:
        """Every value the server shows, read from the run (the console's own state) and the drives."""

        run = self.manager.current
        if run is not None and run.state == "starting" and not run.accepted:  # it may still be refused, and a
            run = self.manager.previous                                         # refused start changes nothing
        found: dict[str, Any] = {"program": "", "job_state": "Ready", "operation": 0, "operations": 0, "line": 0}
        positions: dict[str, float] = {}
        forces: dict[str, float] = {}
        if run is not None:
            snap = run.snapshot()
            positions, forces = snap["positions"], snap["forces"]
            found["program"] = run.program
            found["job_state"] = "Faulted" if run.faulted else JOB_STATES.get(run.state, "Ready")
            index = snap["index"]
            found["operation"] = 0 if index is None else (snap["total"] if run.state == "done" else index + 1)
            found["operations"] = int(snap["total"] or 0)
            found["line"] = int(snap["line"] or 0)
        foreign = self.foreign
        if foreign is not None and (run is None or not run.active) and (run is None or foreign.began > run.started):
            found.update(program=foreign.program, job_state=foreign.state, operation=foreign.operation,
                         operations=foreign.operations, line=foreign.line)
        if (run is None or not run.active) and self.drives is not None:
            positions = {axis: status.actual for axis, status in self.drives.items()}
            forces = {axis: status.force for axis, status in self.drives.items() if status.force is not None}
        if not positions:
            positions = self.at_rest
        for axis in AXES_SHOWN:
            found[f"position.{axis}"] = float(positions.get(axis, 0.0))
            force = forces.get(axis)
            if axis == "P":
                found[f"force.{axis}"] = float(positions.get("P", 0.0))  # the clamp's force is its position, kN
            elif axis in ("X1", "X2") and force is not None:
                found[f"force.{axis}"] = float(force) / 1000.0  # N -> kN
            else:
                found[f"force.{axis}"] = math.nan  # not reported (Z's drive reports torque, not force)
        found["parts"] = self.manager.parts_done
        last = self.manager.last_part
        if last is not None:
            found["last.program"] = last.program
            found["last.when"] = datetime.datetime.fromtimestamp(last.when, datetime.UTC)
            found["last.ok"] = last.ok
            found["last.targets"] = list(last.target_radii)
            found["last.formed"] = list(last.formed_radii)
        found["item_state"] = self._item_state(run)
        return found

    def _item_state(self, run: ConsoleRun | None) -> str:
        if (run is not None and run.active) or (self.foreign is not None and self.foreign.state == "Running"):
            return "Executing"
        if not self.drives_answer:
            return "NotAvailable"
        if (run is not None and run.state in ("stopped", "failed")) or self._drive_fault():
            return "OutOfService"  # a fault or a stop not yet cleared (the next start clears it)
        if self._drives_enabled():
            return "Executing"  # another master has the drives (rbcnc run --link from a terminal, say)
        return "NotExecuting"

    def _drive_fault(self) -> bool:
        from rbcnc.machine.link.cia402 import is_fault

        return self.drives is not None and any(is_fault(status.statusword) for status in self.drives.values())

    def _drives_enabled(self) -> bool:
        from rbcnc.machine.link.cia402 import state_name

        if self.drives is None or self.profile.link.end_state != "disabled":  # (enabled: they hold after a run)
            return False
        return any(state_name(status.statusword) == "operation enabled" for status in self.drives.values())

    async def _update(self) -> None:
        from asyncua import ua

        for key, value in self.values().items():
            if _same(self.shown.values.get(key), value):
                continue
            if key in self.states:
                await self._write_state(key, value)
                continue
            kind, array = self.shown.types[key]
            self.shown.values[key] = value
            await self.shown.nodes[key].write_value(ua.DataValue(ua.Variant(value, kind, is_array=array)))

    async def _probe_drives(self) -> None:
        """Read the idle drives once a second (their positions, a fault, whether they answer at all), on a
        connection of the probe's own that arms no watchdog; never while a run has the drives."""
        from rbcnc.machine.link.client import DriveLink, parse_url

        endpoint = parse_url(self.link or "")
        while True:
            run = self.manager.current
            if run is None or not run.active:
                def read() -> dict[str, Any] | None:
                    probe = DriveLink(self.profile, endpoint, handle_signals=False)
                    try:
                        return probe.status()
                    except Exception:  # noqa: BLE001 - no answer, a refused read: the drives are not there
                        return None
                    finally:
                        probe.bus.close()

                status = await asyncio.to_thread(read)
                if self.manager.current is None or not self.manager.current.active:
                    self.drives = status
                    self.drives_answer = status is not None
                    found = await asyncio.to_thread(foreign_run, self.folder, str(endpoint))
                    if found is not None or (self.foreign is not None and self.foreign.state == "Running"):
                        self.foreign = found or foreign_after(self.foreign, self.folder)
                        if self.foreign is not None and self.foreign.state == "Ended" and not self.foreign.counted:
                            self.foreign.counted = True
                            self.manager.parts_done += 1
            else:
                self.drives, self.drives_answer = None, True
            await asyncio.sleep(PROBE)

    # ------------------------------------------------------------------ events
    def _heard(self, notice: Notice) -> None:
        """A notice from the manager (any thread): onto the server's loop, raised as an event there."""
        loop, queue = self.loop, self.notices
        if loop is None or queue is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(queue.put_nowait, notice)
        except RuntimeError:  # the loop is closing
            pass

    async def _raise_events(self) -> None:
        assert self.notices is not None
        while not self.notices.empty():
            notice = self.notices.get_nowait()
            if notice.kind == "ended":
                continue  # a part done is a result, not an event
            for generator in self.events:
                generator.event.Severity = {"fault": 800, "stopped": 600, "refused": 400}.get(notice.kind, 300)
                generator.event.SourceName = self.profile.name
                await generator.trigger(message=notice.message[:1000])

    # ------------------------------------------------------------------ methods
    async def _start(self, parent, program) -> list:
        from asyncua import ua

        name = program.Value if hasattr(program, "Value") else program
        accepted, reason = await asyncio.to_thread(self._start_named, name if isinstance(name, str) else "")
        if accepted:
            await self._update()  # Job/State says Running before the answer arrives
        return [ua.Variant(accepted, ua.VariantType.Boolean), ua.Variant(reason, ua.VariantType.String)]

    def _start_named(self, name: str) -> tuple[bool, str]:
        """The console's start path for a program of its folder: (accepted, why not)."""
        if not name:
            return self._refuse("Start needs a program's name (a .rbp of the programs folder)")
        try:
            path = self.folder.path(name)
        except NotInFolder:
            return self._refuse(f"{name[:80]!r} is not a program of the programs folder")
        if not os.path.isfile(path):
            return self._refuse(f"{name} is not in the programs folder")
        checked = self.folder.check(name)
        setup = checked.compiled.setup
        if not checked.errors and setup is not None and setup.machine.name != self.profile.name:
            return self._refuse(f"{name} is for the machine {setup.machine.name}; this is {self.profile.name}")
        try:
            self.manager.start_checked(name, path, checked, self.link, self.link is not None)
        except Refused as exc:
            return False, str(exc)
        return True, ""

    def _refuse(self, why: str) -> tuple[bool, str]:
        self.manager.notify(Notice("refused", f"start refused: {why}"))
        return False, why

    async def _stop(self, parent) -> list:
        run = self.manager.current  # on the loop, at once: the link's one stop path takes it at its next poll
        if run is not None and run.active:
            run.press_stop("stopped over OPC UA")
        elif self.foreign is not None and self.foreign.state == "Running":
            self.foreign.interrupt()  # a run from a terminal: its Ctrl-C, which takes its link's one stop path
        return []

    async def _continue(self, parent) -> Any:
        from asyncua import ua

        run = self.manager.current
        if run is None or not run.press_continue():  # no run holds at an M0
            bad: Any = ua.StatusCodes.BadInvalidState
            return ua.StatusCode(bad)
        return []


@dataclass
class Foreign:
    """A run from a terminal (``rbcnc run --link``) of a program of the folder, on this server's drives, as its
    journal tells it (the program's default journal, beside it)."""

    program: str
    journal: str
    pid: int
    began: float
    state: str  # Running, Ended, Stopped
    operation: int
    operations: int
    line: int
    counted: bool = False

    def interrupt(self) -> None:
        """Ctrl-C to the run's process (its own stop path: quick stop, journal, watchdog), once it is sure the
        process is that run's: an rbcnc process whose command line names the program."""
        import signal

        if _runs(self.pid, self.program):
            try:
                os.kill(self.pid, signal.SIGINT)
            except OSError:
                pass


FOREIGN_AGE = 600.0  # s: a journal not written for longer belongs to no run under way (a run writes every move)


def foreign_run(folder: ProgramFolder, endpoint: str) -> Foreign | None:
    """The run under way from a terminal of a program of ``folder`` on the drives at ``endpoint``, if any: its
    journal written lately, its start (or resume) naming a process that is alive and an rbcnc run of it."""
    for name in folder.names():
        found = _journal_run(folder, name, endpoint)
        if found is not None and found.state == "Running":
            return found
    return None


def foreign_after(before: Foreign | None, folder: ProgramFolder) -> Foreign | None:
    """The run from a terminal seen under way before, as its journal tells it now it has gone (ended, stopped)."""
    if before is None:
        return None
    after = _journal_run(folder, before.program, None, before.pid)
    if after is None or after.state == "Running":  # its process died without a word: the drives' watchdog
        return Foreign(before.program, before.journal, before.pid, before.began, "Stopped", before.operation,
                       before.operations, before.line)
    return after


def _journal_run(folder: ProgramFolder, name: str, endpoint: str | None, pid: int | None = None) -> Foreign | None:
    from rbcnc.jobs import linked
    from rbcnc.machine.link import journal as journals

    try:
        journal = linked.default_journal(folder.path(name))
        if time.time() - os.stat(journal).st_mtime > FOREIGN_AGE:
            return None
        seen = journals.glance(journal, 50)
    except (NotInFolder, OSError, journals.JournalError):
        return None
    began = [e for e in [seen.start, *seen.tail] if e.get("event") in ("start", "resume")]
    latest = began[-1] if began else seen.start
    who, at, where = latest.get("pid"), latest.get("t"), seen.start.get("endpoint")
    if not isinstance(who, int) or isinstance(who, bool) or not isinstance(at, int | float):
        return None
    if (pid is not None and who != pid) or (endpoint is not None and where != endpoint):
        return None
    stopped = seen.stopped is not None and isinstance(seen.stopped.get("t"), int | float) and seen.stopped["t"] >= at
    moves = seen.start.get("moves")
    lines = [e.get("line") for e in seen.tail if e.get("event") in ("sent", "done") and isinstance(e.get("line"), int)]
    if seen.finished():
        state = "Ended"
    elif stopped:
        state = "Stopped"
    elif _runs(who, name):
        state = "Running"
    else:
        return None
    return Foreign(name, journal, who, float(at), state, seen.next_index + (state == "Running"),
                   moves if isinstance(moves, int) and not isinstance(moves, bool) else 0,
                   lines[-1] if lines else 0)


def _runs(pid: int, program: str) -> bool:
    """Process ``pid`` is alive and is an rbcnc run of ``program`` (Linux: its command line)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as handle:
            words = handle.read(64 * 1024).split(b"\0")
    except OSError:
        return False
    said = b" ".join(words)
    return b"rbcnc" in said and b"run" in words and any(word.endswith(program.encode()) for word in words)


def _node(identifier: Any, ns: Any) -> Any:
    """A NodeId (asyncua's annotations name its own integer and string types; Python's serve)."""
    from asyncua import ua

    return ua.NodeId(identifier, ns)


def _same(before: Any, after: Any) -> bool:
    if isinstance(before, float) and isinstance(after, float):
        return before == after or (math.isnan(before) and math.isnan(after))
    if isinstance(before, list) and isinstance(after, list):
        return len(before) == len(after) and all(_same(a, b) for a, b in zip(before, after))
    return bool(before == after)


def _argument(name: str, kind: int, what: str):
    from asyncua import ua

    argument = ua.Argument()
    argument.Name = name
    number: Any = kind
    argument.DataType = ua.NodeId(number)
    argument.ValueRank = -1
    argument.ArrayDimensions = []
    argument.Description = ua.LocalizedText(what)
    return argument


def _shown_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


async def _certificate(host: str, uri: str) -> tuple[str, str]:
    """The server's key and certificate, made once in the private folder (the key 0600)."""
    from pathlib import Path

    from asyncua.crypto.cert_gen import setup_self_signed_certificate
    from cryptography.x509.oid import ExtendedKeyUsageOID

    from rbcnc.files import private

    where = private.folder("opcua")
    key, cert = os.path.join(where, "server-key.pem"), os.path.join(where, "server-cert.der")
    name = socket.gethostname()  # (the DNS name clients check; an address is not one)
    await setup_self_signed_certificate(Path(key), Path(cert), uri, name, [ExtendedKeyUsageOID.SERVER_AUTH],
                                        {"commonName": f"rbcnc {name}", "organizationName": "rbcnc"})
    os.chmod(key, 0o600)
    return key, cert


def _rules():
    """Who may do what (asyncua's PermissionRuleset interface): anonymous sessions browse, read and subscribe;
    users also call methods; nobody writes or changes the address space."""
    from asyncua import ua
    from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, UserRole

    denied: set[Any] = {ua.ObjectIds.WriteRequest_Encoding_DefaultBinary}
    kinds: list[Any] = [kind for kind in USER_TYPES if kind not in denied]
    reading = {ua.NodeId(kind) for kind in kinds}
    call: Any = ua.ObjectIds.CallRequest_Encoding_DefaultBinary
    allowed = {UserRole.User: reading, UserRole.Admin: reading, UserRole.Anonymous: reading - {ua.NodeId(call)}}

    class Rules(PermissionRuleset):
        def check_validity(self, user, action_type_id, body) -> bool:
            return action_type_id in allowed.get(user.role, set())

    return Rules()


def _user_manager(server: MachineServer):
    """asyncua's UserManager interface: anonymous is Anonymous; a name and password must be in the users file."""
    import hashlib

    from asyncua.crypto.permission_rules import User, UserRole
    from asyncua.server.user_managers import UserManager

    class Users(UserManager):
        def get_user(self, iserver, username=None, password=None, certificate=None):
            if username is None:  # an anonymous token (the server offers no certificate tokens; ``certificate``
                return User(role=UserRole.Anonymous)  # is the secure channel's, not a user's)
            text = password.decode("utf-8", "replace") if isinstance(password, bytes) else (password or "")
            key = (username, hashlib.sha256(text.encode("utf-8")).hexdigest())
            if key in server.verified or server.users.check(username, text):
                server.verified[key] = True
                return User(role=UserRole.User, name=username)
            return None

    return Users()


# ---------------------------------------------------------------------- serving it
def serve_in_thread(machine: MachineServer, ready: threading.Event, errors: list[BaseException]):
    """The server on an event loop of its own in a thread (beside the console's): (thread, stop)."""
    state: dict[str, Any] = {}

    async def main() -> None:
        ended = asyncio.Event()
        state["loop"], state["ended"] = asyncio.get_running_loop(), ended
        try:
            await machine.start()
        except BaseException as exc:  # noqa: BLE001 - said by the caller, which waits for ready
            errors.append(exc)
            ready.set()
            return
        ready.set()
        try:
            await machine.run(ended)
        finally:
            await machine.stop()

    def stop() -> None:
        loop, ended = state.get("loop"), state.get("ended")
        if loop is not None and ended is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(ended.set)
            except RuntimeError:
                pass

    thread = threading.Thread(target=lambda: asyncio.run(main()), name="rbcnc-opcua", daemon=True)
    thread.start()
    return thread, stop


def wait_ready(ready: threading.Event, errors: list[BaseException], timeout: float = 60.0) -> None:
    """Wait for a server started in a thread; its failure raised here (OpcUaRefused, OSError)."""
    deadline = time.monotonic() + timeout
    while not ready.wait(0.1):
        if time.monotonic() > deadline:
            raise OpcUaRefused("the OPC UA server did not start within a minute")
    if errors:
        raise errors[0]
