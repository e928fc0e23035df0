"""Streaming the canon to CiA 402 drives over Modbus TCP.

Before motion the link reads every drive twice: a drive in fault, moving,
driven by another master (its controlword or target changing, or a set-point
pending) or standing away from the state the program was checked against
refuses the start with nothing written.  Then every drive is brought to
*operation enabled*.  Each operation's axes get their set-points (target,
velocity, acceleration) first and their bit-4 edges together, with velocities
scaled so that they arrive together; the link waits for every set-point
acknowledge, then for target reached within a deadline derived from the
planned duration.  Every poll reads every drive's status *and* the controlword
and target last written, so a fault, a drive leaving operation enabled or a
write by anyone else stops the run.

Every way a run ends goes through :meth:`DriveLink._stop`, the one stop path:
quick stop to every drive it can reach (its own short timeout; one fresh
connection when the old one is what failed, or was cut mid-request), then the
``stopped`` journal line, then the report (a :class:`LinkError`).  SIGINT,
SIGTERM and SIGHUP lead there too (a second signal does not skip it), and so
does the end of the process while a run is under way.  The journal is written
ahead of each set-point (``sent``) and after it is reached (``done``).
"""

from __future__ import annotations

import atexit
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rbcnc import canon
from rbcnc.canon import AXES, Op
from rbcnc.runtime.collector import held_off

from ..motion import home_stages, op_duration
from ..profile import GAUGE_RADIUS, GAUGE_STATUS, GAUGE_VALID, MachineProfile
from ..safety import Monitor
from . import cia402, stream
from .bus import Bus, Endpoint, LinkError, RefusedRequest, StartRefused, parse_url
from .journal import Journal, JournalError
from .registers import RegisterMap

__all__ = ["DriveLink", "Endpoint", "LinkError", "RefusedRequest", "StartPlan", "StartRefused", "parse_url"]

_NAMED = {
    "SIGINT": "interrupted (Ctrl-C, SIGINT)",
    "SIGTERM": "terminated (SIGTERM)",
    "SIGHUP": "the terminal hung up (SIGHUP)",
    "SIGQUIT": "quit (Ctrl-\\, SIGQUIT)",
    "SIGPIPE": "the output was closed (SIGPIPE)",
    "SIGXFSZ": "a file grew past its size limit (SIGXFSZ)",
    "SIGXCPU": "the CPU time limit was reached (SIGXCPU)",
    "SIGALRM": "an alarm went off (SIGALRM)",
}
# Signals whose default is to end the process without Python's say: every one goes through the stop path.
# Not here: KILL and STOP (cannot be caught: the drives' watchdog is for them), the faults of the process
# itself (SEGV, BUS, FPE, ILL: a handler in Python would return into the fault), and the signals whose default
# does not end a process (CHLD, CONT, TSTP, TTIN, TTOU, URG, WINCH).
_NOT_CAUGHT = {"SIGKILL", "SIGSTOP", "SIGSEGV", "SIGBUS", "SIGFPE", "SIGILL", "SIGCHLD", "SIGCONT", "SIGTSTP",
               "SIGTTIN", "SIGTTOU", "SIGURG", "SIGWINCH"}


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:  # a real-time signal without a name of its own
        return f"SIGRTMIN+{signum - signal.SIGRTMIN}" if hasattr(signal, "SIGRTMIN") else f"signal {signum}"


def ending_signals() -> list[int]:
    """The catchable signals whose default ends the process (the real-time ones included)."""
    return [int(s) for s in sorted(signal.valid_signals()) if _signal_name(int(s)) not in _NOT_CAUGHT]


def describe_signal(signum: int) -> str:
    name = _signal_name(signum)
    return _NAMED.get(name, f"ended by {name}")


SIGNALS = {signum: describe_signal(signum) for signum in ending_signals()}


class Interrupted(BaseException):
    """A signal ended the run (a BaseException: no ``except Exception`` in a driver swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(describe_signal(signum))
        self.signum = signum


@dataclass(slots=True)
class AxisStatus:
    statusword: int
    actual: float
    error_code: int
    controlword: int | None = None  # as read back (None: the server does not let it be read)
    target: int | None = None  # counts, as read back
    torque: int | None = None  # ‰ of rated torque (None: the drives report none)
    force: float | None = None  # what that means on this axis: N (N·m for Z), link.force_per_permille


@dataclass(slots=True)
class StartPlan:
    """Where a run starts and the state the drives must be found in.

    ``expected``: axis -> position the checked program starts from (within the
    axis' window); ``on_the_way``: axis -> (start, target) of an interrupted
    operation, where anything between is accepted.  Axes in neither are taken
    as found (Z on a fresh run: the upper roll stands wherever the profile was
    loaded)."""

    first: int = 0
    expected: dict = field(default_factory=dict)
    on_the_way: dict = field(default_factory=dict)
    reset_faults: bool = False
    journal_path: str | None = None
    append: bool = False  # go on with an existing journal (resume) instead of creating one
    header: dict = field(default_factory=dict)  # start (or resume) line fields
    what: str = "the program"  # for messages: "the program", "operation 7 (resume)", …
    next_step: str | None = None  # what an operator does when the start is refused for the position
    measured: dict = field(default_factory=dict)  # (a resume) operation index -> the journal's measured line after it
    adjusted: dict = field(default_factory=dict)  # (a resume) operation index -> the feed the force loop sent there


def _rounded(forces: dict[str, float]) -> dict[str, float]:
    return {axis: round(value, 1) for axis, value in forces.items()}


class DriveLink:
    """Runs the canon on the drives."""

    def __init__(self, profile: MachineProfile, endpoint: Endpoint, interactive: bool = False, confirm=None,
                 say=None, handle_signals: bool = True, controller=None, measure: str = "gauge", ask=None) -> None:
        from rbcnc.forming.control import PassLoop

        self.profile = profile
        self.controller = controller if profile.adjusts_feeds else None  # forming.control.Controller
        self.loop = PassLoop(self.controller) if self.controller is not None else None
        self.applied: list = []  # forming.control.Applied: what the force loop did this run
        self.sent_feeds: dict[int, dict[str, float]] = {}  # index -> the side-roll feed sent instead of the plan's
        # a measured pass: "gauge" where the profile has one, "ask" the operator (``ask(line, aim)``), "off"
        self.measure = measure
        self.ask = ask
        self.no_gauge = False  # the rack refused the gauge's registers: said once, passes run from the force
        self.single_reads = True  # the force loop samples one torque register (until a rack refuses that)
        self.timing = profile.link.timing
        self.map = RegisterMap.of(profile, endpoint.unit)
        self.bus = Bus(endpoint, self.map)
        self.journal: Journal | None = None
        self.plans = self.map.read_plans()
        self.plan_level = 0
        self.interactive = interactive
        self.confirm = confirm
        self.say = say or (lambda text: None)
        self.handle_signals = handle_signals
        self.set_points_sent = 0
        self.motion_time = 0.0  # wall time spent waiting for motion to finish
        self.written_cw: dict[str, int | None] = {}
        self.written_target: dict[str, int | None] = {}
        self.wrote = False  # anything written to the drives yet
        self.enabled = False
        self.running = False
        self.stopping = False
        self.stop_reason: str | None = None
        self.quick_stopped: list[str] = []
        self.unconfirmed: list[str] = []  # quick stops written that no drive confirmed (no answer, or not taken)
        self.not_taken: list[str] = []  # quick stops answered, but the drive still reports operation enabled
        self.stop_states: dict[str, str] = {}  # axis -> what it reported at the stop: quick stop active, fault, disabled
        self.silent = False  # the stop path went silent: the watchdogs stop what did not confirm
        self.answered: threading.Event | None = None  # the operator's last question: set once it is answered
        self.watched: list[str] = []  # axes whose communication watchdog this link armed
        self.signals_seen: list[int] = []
        self.deferred_signal: int | None = None  # a SIGPIPE that came during a request
        self._keeping = threading.Event()  # set: the watchdog keeper ends
        self._keeper: threading.Thread | None = None
        self.index: int | None = None
        self.op: Op | None = None
        self.start_status: dict[str, AxisStatus] = {}
        self.stop_requested: str | None = None  # set from another thread (request_stop)
        self.observer: Callable[[dict[str, AxisStatus]], None] | None = None  # on every poll: a console's live axes
        self.measures = self.map.has("torque")  # the drives report their torque (drive-link v1.1)
        self.peak: dict[str, float] = {}  # axis -> the largest force read during the operation under way
        self.last_force: dict[str, float] = {}
        self.moving: tuple[str, ...] = ()  # the axes of the move under way
        self._range: dict[str, tuple[int, int]] = {}  # axis -> the lowest and highest reading during the move
        self._readings: dict[str, int] = {}  # axis -> how many readings during the move
        self.heard_torque = False  # any reading but 0 so far
        self._inline: Any = None  # forming.inline.InlineLoop: the gauge along the continuous pass under way
        self._inline_plan = 0.0  # the exit roll's planned feed where the pass stands (before its correction)
        self._inline_read = 0.0  # Z at the gauge's last reading
        self._inline_end = math.nan  # Z where the last streamed run of the pass ended

    @property
    def keepalive(self) -> float:
        """The longest the link may leave the drives unread while it waits (a hold, a dwell): a quarter
        of their watchdog's time, and never more than 50 ms (a fault at a hold is seen at once)."""
        return min(0.05, self.timing.watchdog / 4)

    def request_stop(self, reason: str = "stopped by the operator") -> None:
        """Stop from another thread (the console's Stop button): the run leaves
        through the one stop path at its next poll, at most ``timing.poll`` later."""
        self.stop_requested = reason

    def check_drives(self) -> dict[str, AxisStatus]:
        """One poll as every wait does it (for a hold at an M0): the drives read
        and watched, the observer told, a requested stop taken."""
        status = self.status()
        self._polled(status)
        return status

    def _polled(self, status: dict[str, AxisStatus], watch: bool = True) -> None:
        if self.deferred_signal is not None and self.running and not self.stopping:
            self.stopping = True
            raise Interrupted(self.deferred_signal)
        if self.observer is not None:
            self.observer(status)
        if watch:
            self._watch(status)
        if self.stop_requested is not None and self.running:
            raise LinkError(self.stop_requested)

    # ------------------------------------------------------------------ status
    @property
    def watches_writes(self) -> bool:
        return self.plans[self.plan_level][1]

    def _image(self) -> dict[int, int]:
        """The registers of every axis the current read plan covers; a server
        that refuses a plan gets the next, finer one."""
        while True:
            image: dict[int, int] = {}
            try:
                for first, count, axis in self.plans[self.plan_level][0]:
                    for offset, value in enumerate(self.bus.read(first, count, axis)):
                        image[first + offset] = value
                return image
            except RefusedRequest:
                if self.plan_level == len(self.plans) - 1:
                    if not self.measures:
                        raise
                    self._measure_nothing("the drive rack refuses reads of the torque objects")
                    continue
                self.plan_level += 1

    def status(self) -> dict[str, AxisStatus]:
        m = self.map
        image = self._image()
        found = {}
        for axis in AXES:
            actual_at = m.address(axis, "actual")
            target_at = m.address(axis, "target")
            torque = m.signed16(image[m.address(axis, "torque")]) if self.measures else None
            found[axis] = AxisStatus(
                image[m.address(axis, "statusword")],
                m.units(axis, m.from_words([image[actual_at], image[actual_at + 1]])),
                image[m.address(axis, "error_code")],
                image.get(m.address(axis, "controlword")),
                m.from_words([image[target_at], image[target_at + 1]]) if target_at in image else None,
                torque,
                None if torque is None else torque * self.profile.link.force_per_permille[axis],
            )
        return found

    def _measure_nothing(self, why: str) -> None:
        """Run as drive-link v1.0: no torque read, said once."""
        self.say(f"{why}: this machine measures no force; the run goes on as planned")
        self.map = self.map.without("torque")
        self.bus.map = self.map
        self.measures = False
        self.plans, self.plan_level = self.map.read_plans(), 0

    STUCK_MOVE = 1.0  # mm: a side roll that moves this far under load changes the force it reads …
    STUCK_READINGS = 5  # … over at least this many readings during the move

    def _forces(self, status: dict[str, AxisStatus]) -> None:
        """The forces read: kept for the journal and the observer, and checked — a side roll pushing past
        the machine's limit stops the run as a fault does."""
        limit = self.profile.side_roll_force_kn * 1000.0
        for axis, axis_status in status.items():
            force, torque = axis_status.force, axis_status.torque
            if force is None or torque is None:
                continue
            self.heard_torque = self.heard_torque or torque != 0
            self.last_force[axis] = force
            if abs(force) > abs(self.peak.get(axis, 0.0)):
                self.peak[axis] = force
            if axis in self.moving:
                low, high = self._range.get(axis, (torque, torque))
                self._range[axis] = (min(low, torque), max(high, torque))
                self._readings[axis] = self._readings.get(axis, 0) + 1
            if axis in ("X1", "X2") and abs(force) > limit:
                raise LinkError(f"side roll {axis} pushes {abs(force) / 1000:.1f} kN, past the machine's limit "
                                f"{self.profile.side_roll_force_kn:g} kN (limits.side_roll_force_kN)", axis)

    def _check_sensors(self, moved: dict[str, float]) -> None:
        """After a move: a side roll that moved ``STUCK_MOVE`` or more under load and read one torque value
        throughout has a stuck sensor or feedback (it would hide an overload): the run stops."""
        for axis, distance in moved.items():
            low, high = self._range.get(axis, (0, 0))
            if self._readings.get(axis, 0) < self.STUCK_READINGS:
                continue  # a move too quick for the polls to see the force change: no ground to call it stuck
            if axis in ("X1", "X2") and distance >= self.STUCK_MOVE and low == high and abs(low) > 5:
                raise LinkError(f"the torque reading of side roll {axis} did not change while it moved "
                                f"{distance:.1f} mm under load ({low} ‰ throughout): its sensor or feedback is "
                                "stuck", axis)
        self._range, self._readings = {}, {}

    def _watch(self, status: dict[str, AxisStatus]) -> None:
        """What every poll checks: faults; once enabled, every drive still
        enabled; nobody else's writes; and the forces the drives report."""
        for axis, axis_status in status.items():
            if cia402.is_fault(axis_status.statusword):
                raise LinkError(f"drive {axis} faulted: {cia402.describe_error(axis_status.error_code)}", axis)
        if self.measures:
            self._forces(status)
        if self.enabled:
            for axis, axis_status in status.items():
                if axis_status.statusword & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                    raise LinkError(f"drive {axis} left operation enabled (now {cia402.state_name(axis_status.statusword)}): "
                                    "its own stop input, or another master", axis)
        if self.watches_writes:
            for axis, axis_status in status.items():
                if self.written_cw.get(axis) is not None and axis_status.controlword != self.written_cw[axis]:
                    raise LinkError(f"another master wrote to drive {axis}: its controlword reads 0x{axis_status.controlword:04X}, "
                                    f"this link last wrote 0x{self.written_cw[axis]:04X}", axis)
                last = self.written_target.get(axis)
                if last is not None and axis_status.target is not None and axis_status.target != last:
                    raise LinkError(f"another master wrote to drive {axis}: its target reads "
                                    f"{self.map.units(axis, axis_status.target):.3f}, this link last wrote "
                                    f"{self.map.units(axis, last):.3f}", axis)

    def _wait(self, what: str, test, timeout: float, axis: str | None = None, watch=True) -> dict[str, AxisStatus]:
        deadline = time.monotonic() + timeout
        while True:
            status = self.status()
            self._polled(status, watch)
            if test(status):
                return status
            if time.monotonic() > deadline:
                raise LinkError(f"{what}: not within {timeout:.2f} s", axis)
            time.sleep(self.timing.poll)

    def _write_cw(self, axis: str, word: int) -> None:
        self.wrote = True
        self.bus.write(self.map.address(axis, "controlword"), [word], axis)
        self.written_cw[axis] = word

    # ------------------------------------------------------------------ start
    def _read_start(self, plan: StartPlan) -> tuple[dict[str, AxisStatus], list[str]]:
        """Read the drives twice; refuse (nothing written) on another master,
        motion or a start state away from the plan's.  The faulted axes to reset."""
        first = self.status()
        time.sleep(self.timing.master_gap)
        second = self.status()
        problems, faulted = [], []
        refused_for = set()  # "fault", "position", "master": what the next step is about
        for axis in AXES:
            a, b = first[axis], second[axis]
            window = self.profile.position_window(axis)
            unit = "kN" if axis == "P" else "mm"
            enabled = b.statusword & cia402.STATE_MASK == cia402.OPERATION_ENABLED
            if enabled and (a.controlword != b.controlword or a.target != b.target):
                problems.append(f"{axis}: its controlword or target changed between two reads "
                                f"{self.timing.master_gap * 1000:.0f} ms apart: another master is driving it")
                refused_for.add("master")
            elif enabled and ((b.controlword or 0) & 0x0010 or b.statusword & cia402.SET_POINT_ACK):
                problems.append(f"{axis}: a set-point is pending: another master is driving it")
                refused_for.add("master")
            if abs(a.actual - b.actual) > 1.5 / self.map.scale[axis]:
                problems.append(f"{axis}: moving ({a.actual:.3f} -> {b.actual:.3f} {unit} in {self.timing.master_gap * 1000:.0f} ms)")
                refused_for.add("master")
            if cia402.is_fault(b.statusword):
                if plan.reset_faults:
                    faulted.append(axis)
                else:
                    problems.append(f"{axis}: in fault: {cia402.describe_error(b.error_code)}")
                    refused_for.add("fault")
            if axis in plan.on_the_way:
                start, target = plan.on_the_way[axis]
                low, high = min(start, target) - window, max(start, target) + window
                if not low - 1e-9 <= b.actual <= high + 1e-9:
                    problems.append(f"{axis}: stands at {b.actual:.3f} {unit}; the interrupted operation runs from "
                                    f"{start:.3f} to {target:.3f} (window ±{window:g})")
                    refused_for.add("position")
            elif axis in plan.expected and abs(b.actual - plan.expected[axis]) > window + 1e-9:
                problems.append(f"{axis}: stands at {b.actual:.3f} {unit}; {plan.what} starts from "
                                f"{plan.expected[axis]:.3f} (window ±{window:g})")
                refused_for.add("position")
        if problems:
            error = StartRefused("refused to start, nothing was sent:\n  " + "\n  ".join(problems))
            steps = []
            if "fault" in refused_for:
                steps.append("clear the cause of the fault, then add --reset-faults")
            if "position" in refused_for and plan.next_step:
                steps.append(plan.next_step)
            if "master" in refused_for:
                steps.append("make sure no other controller is driving the machine, and wait until it stands still")
            error.next_step = "; ".join(steps) or None
            raise error
        for axis in AXES:
            self.written_cw[axis] = second[axis].controlword
            self.written_target[axis] = second[axis].target
        return second, faulted

    def _recheck(self, ops: list[Op], plan: StartPlan, position: dict) -> None:
        """The rest of the program, checked again from the positions read."""
        monitor = Monitor(self.profile)
        monitor.position.update(position)
        for index in range(plan.first, len(ops)):
            problems = monitor.problems(ops[index])
            if index == plan.first and ops[index].aim is not None:
                problems = stream.checked(problems)  # a resumed pass: the exit roll where the gauge's correction left it
            if problems:
                error = StartRefused(f"refused to start, nothing was sent: from the positions read, operation {index} "
                                     f"(line {ops[index].line}) would be unsafe: {problems[0].message}", problems[0].axis)
                error.next_step = plan.next_step
                raise error
            monitor.apply(ops[index])

    def _reset_faults(self, faulted: list[str]) -> None:
        for axis in faulted:
            self._write_cw(axis, cia402.DISABLE_VOLTAGE)
            self._write_cw(axis, cia402.FAULT_RESET)
            if self.journal:
                self.journal.write(event="fault_reset", axis=axis, error_code=self.start_status[axis].error_code,
                                   error=cia402.describe_error(self.start_status[axis].error_code))
        if faulted:
            self._wait("resetting the faults", lambda s: not any(cia402.is_fault(s[a].statusword) for a in faulted),
                       self.timing.step_timeout, faulted[0], watch=False)

    # ------------------------------------------------------------------ the communication watchdog
    def _arm_watchdog(self) -> None:
        """Arm every drive's communication watchdog for this connection (drive-link v1.1): from now on
        a master that goes silent for longer than ``timing.watchdog`` — killed, frozen, cut off — has its
        drives quick-stopped by the drives themselves.  A rack without it is said once, loudly."""
        if not self.map.has("watchdog"):
            self.say("the machine profile names no communication watchdog (link.offsets.watchdog: null): "
                     "if this controller dies mid-move, nothing stops the drives but the emergency stop")
            return
        ms = max(1, round(self.timing.watchdog * 1000))
        missing = []
        for axis in AXES:
            address = self.map.address(axis, "watchdog")
            try:
                self.wrote = True
                self.bus.write(address, [ms], axis)
                armed = self.bus.read(address, 1, axis)[0] == ms
            except RefusedRequest:
                armed = False
            if armed:
                self.watched.append(axis)
            else:
                missing.append(axis)
        self._start_keeper()  # before the journal's fsync: a slow disk must not starve the watchdogs just armed
        if self.journal is not None:
            self.journal.write(event="watchdog", ms=ms, armed=list(self.watched))
        if missing:
            self.say(f"drive{'s' if len(missing) > 1 else ''} {' '.join(missing)} did not take the communication "
                     f"watchdog ({ms} ms): if this controller dies mid-move, nothing stops "
                     f"{'them' if len(missing) > 1 else 'it'} but the emergency stop")

    PATIENCE = 5.0  # s: the longest the keeper feeds the watchdog for a link thread that sends nothing itself

    def _keep(self) -> None:
        """Feed the watchdog while the link's own thread is held up in something that is not a request —
        a journal's fsync on a busy disk, a slow terminal — for at most ``PATIENCE``: a link thread that
        sends nothing for longer is taken as hung, and the drives' watchdog is left to act.  A dead or
        frozen process stops this thread with it; a cut cable fails its reads: neither is covered up."""
        address = self.map.address(AXES[0], "statusword")
        while not self._keeping.wait(self.keepalive / 2):
            now = time.monotonic()
            if now - self.bus.last < self.keepalive / 2 or now - self.bus.last_own > self.PATIENCE:
                continue
            try:
                self.bus.read(address, 1, None, keeper=True)
            except LinkError:
                pass  # the link's own next request finds out, and stops

    def _start_keeper(self) -> None:
        if self.watched and self._keeper is None:
            self._keeper = threading.Thread(target=self._keep, name="rbcnc-watchdog-keeper", daemon=True)
            self._keeper.start()

    def _stop_keeper(self) -> None:
        self._keeping.set()
        if self._keeper is not None:
            self._keeper.join(1.0)

    def _disarm_watchdog(self, axes: list[str]) -> None:
        """Write 0 (off) to the watchdogs this link armed, once the drives are at rest."""
        for axis in axes:
            if axis in self.watched:
                self.bus.write(self.map.address(axis, "watchdog"), [0], axis)
                self.watched.remove(axis)

    def _finish(self) -> None:
        """The program ended with every drive at rest: leave them in the profile's end state
        (``disabled``: shutdown, no torque; ``enabled``: holding), then disarm the watchdog."""
        if self.profile.link.end_state == "disabled":
            for axis in AXES:
                self._write_cw(axis, cia402.SHUTDOWN)
            self._wait("bringing the drives to ready to switch on at the end",
                       lambda s: all(s[a].statusword & cia402.STATE_MASK == cia402.READY_TO_SWITCH_ON for a in AXES),
                       self.timing.step_timeout, watch=False)
            self.enabled = False
        self._disarm_watchdog(list(self.watched))

    def _hold(self, confirm) -> bool:
        """Wait for the operator's answer with the drives watched: ``confirm`` runs in a thread of its own
        while this one keeps polling — every poll feeds the watchdog, sees a fault and takes a stop.  An
        input that ends (EOF, an abort) is a no."""
        return bool(self._answer(lambda: bool(confirm())))

    def enable(self) -> dict[str, AxisStatus]:
        """Mode profile position, then shutdown → switch on → enable operation on every drive."""
        m = self.map
        status = self.status()
        self._watch(status)
        for axis in AXES:
            self.wrote = True
            self.bus.write(m.address(axis, "mode"), [cia402.PROFILE_POSITION], axis)
        for word, state in ((cia402.SHUTDOWN, cia402.READY_TO_SWITCH_ON), (cia402.SWITCH_ON, cia402.SWITCHED_ON),
                            (cia402.ENABLE_OPERATION, cia402.OPERATION_ENABLED)):
            for axis in AXES:
                if status[axis].statusword & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                    self._write_cw(axis, word)
                elif self.written_cw.get(axis) != cia402.ENABLE_OPERATION:
                    self._write_cw(axis, cia402.ENABLE_OPERATION)  # enabled, but bit 4 state unknown: make it ours
            status = self._wait(
                f"bringing the drives to {cia402.state_name(state)}",
                lambda s, state=state: all(
                    s[a].statusword & cia402.STATE_MASK in (state, cia402.OPERATION_ENABLED) for a in AXES),
                self.timing.step_timeout,
            )
        for axis in AXES:
            if status[axis].statusword & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                raise LinkError(f"drive {axis} did not reach operation enabled ({cia402.state_name(status[axis].statusword)})", axis)
        self.enabled = True
        return status

    # ------------------------------------------------------------------ the stop path
    CONFIRM = 0.3  # s: how long the stop path reads a quick-stopped drive for its confirmation

    def _quick_stop_all(self) -> list[str]:
        """Quick stop to every axis it can reach, on its own short timeout (a fresh connection when the
        old one failed or was cut mid-request), then each drive's statusword read until it confirms:
        quick stop active, fault, or disabled.  Only a drive that confirmed counts as stopped, and only
        its watchdog is disarmed.  Where any drive did not confirm, the link goes silent on the
        connection that armed the watchdogs, so that those drives stop by themselves.  Returns the
        drives that confirmed."""
        reached: list[str] = []
        fresh = False
        if not self.bus.alive or self.bus.busy:
            fresh = self.bus.reconnect(self.timing.stop_timeout)
            if not fresh:
                self._go_silent()
                return reached
        self.bus.set_timeout(self.timing.stop_timeout)
        for axis in AXES:
            for attempt in (1, 2):
                try:
                    self.bus.write(self.map.address(axis, "controlword"), [cia402.QUICK_STOP], axis)
                    reached.append(axis)
                    break
                except RefusedRequest:
                    break  # the rack answered: this drive refused, go on with the others
                except LinkError:
                    if axis not in self.unconfirmed:
                        self.unconfirmed.append(axis)  # written, never answered: it may yet land
                    if attempt == 2 or fresh or not self.bus.reconnect(self.timing.stop_timeout):
                        self._go_silent()
                        return []  # the connection is gone: nothing can be confirmed, the watchdogs act
                    fresh = True
        self.unconfirmed = [axis for axis in self.unconfirmed if axis not in reached]
        confirmed = self._confirmed(reached)
        self.not_taken = [axis for axis in reached if axis not in confirmed]
        self.unconfirmed += self.not_taken
        try:  # quick-stopped: the drives stand; their watchdog would only add a fault (0x8130) to the stop
            self._disarm_watchdog([axis for axis in confirmed if axis in self.watched])
        except LinkError:
            pass  # then it fires: a quick stop and a fault, which is as stopped
        if self.unconfirmed or len(confirmed) < len(AXES):
            self._go_silent()
        return confirmed

    def _confirmed(self, axes: list[str]) -> list[str]:
        """The drives among ``axes`` whose statusword says they left operation enabled (quick stop active,
        fault, disabled), read until all have or ``CONFIRM`` has passed."""
        confirmed: list[str] = []
        deadline = time.monotonic() + self.CONFIRM
        waiting = list(axes)
        while waiting:
            for axis in list(waiting):
                try:
                    (word,) = self.bus.read(self.map.address(axis, "statusword"), 1, axis)
                except LinkError:
                    continue  # unread: not confirmed (yet)
                if word & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                    confirmed.append(axis)
                    waiting.remove(axis)
                    self.stop_states[axis] = "fault" if cia402.is_fault(word) else \
                        "quick stop active" if word & cia402.STATE_MASK == cia402.QUICK_STOP_ACTIVE else "disabled"
            if not waiting or time.monotonic() >= deadline:
                break
            time.sleep(0.01)
        return [axis for axis in AXES if axis in confirmed]

    def _go_silent(self) -> None:
        """Nothing more on the connection that armed the watchdogs: a drive that did not confirm its quick
        stop then hears its master fall silent, and quick-stops and faults itself (drive-link v1.1)."""
        self.silent = True
        self._keeping.set()
        self.bus.close()

    def _stop(self, reason: str, axis: str | None = None, signum: int | None = None) -> list[str]:
        """The one stop path: quick stop first, the journal second (the report is the caller's)."""
        self.stopping = True
        if self.stop_reason is not None:
            return self.quick_stopped
        self.stop_reason = reason
        self.quick_stopped = self._quick_stop_all() if self.wrote else []
        if self.journal is not None:
            try:
                self.journal.write(event="stopped", index=self.index, line=self.op.line if self.op else None,
                                   axis=axis, reason=reason, quick_stop=self.quick_stopped,
                                   **({"unconfirmed": self.unconfirmed} if self.unconfirmed else {}),
                                   **({"not_taken": self.not_taken} if self.not_taken else {}),
                                   **({"states": self.stop_states} if self.stop_states else {}),
                                   **({"signal": signum} if signum is not None else {}))
            except JournalError:
                pass  # the journal is what failed: the report says so
        return self.quick_stopped

    def _on_signal(self, signum, frame) -> None:
        self.signals_seen.append(signum)
        if self.stopping or not self.running:
            return  # already on the stop path: a second Ctrl-C does not skip it
        if signum == getattr(signal, "SIGPIPE", None) and self.bus.busy:
            # maybe the drives' connection, cut under this request: if so the request fails and says so;
            # if the request goes through, the signal came from elsewhere and ends the run at the next poll
            self.deferred_signal = signum
            return
        self.stopping = True
        raise Interrupted(signum)

    def _at_exit(self) -> None:
        if self.running and self.stop_reason is None:
            self._stop("the process ended while the run was under way")
            self.bus.close()

    # ------------------------------------------------------------------ moves
    def _velocities(self, op: Op, position: dict, seconds: float) -> dict[str, tuple[float, float]]:
        """Per moving axis (velocity, acceleration) so that all arrive together in ``seconds``."""
        axes = self.profile.axes
        out = {}
        for axis, target in op.axes:
            distance = abs(target - position[axis])
            if distance <= 0:
                continue
            accel = axes[axis].accel
            rate = axes[axis].rate
            if op.kind == canon.FEED and axis == "Z":
                rate = min((op.feed or rate * 60) / 60, rate)
            if seconds <= 0 or accel * seconds * seconds < 4 * distance:
                out[axis] = (rate, accel)
                continue
            # trapezoid of duration `seconds`: v² − a·T·v + a·d = 0, smaller root
            # (never below 0 under the root: at a = 4d/T² exactly, rounding may make it -1e-16)
            velocity = (accel * seconds - math.sqrt(max(0.0, accel * accel * seconds * seconds - 4 * accel * distance))) / 2
            floor = 1.0 / self.map.scale[axis]  # never a velocity that rounds to 0 counts/s
            out[axis] = (min(max(velocity, floor), rate), accel)
        return out

    def _move(self, op: Op, targets: tuple, position: dict, index: int) -> dict[str, AxisStatus]:
        for axis, target in targets:
            limits = self.profile.axes[axis]
            if not (math.isfinite(target) and limits.min - 1e-9 <= target <= limits.max + 1e-9):
                raise LinkError(f"refused: {axis}={target:g} is outside its travel {limits.min:g} … {limits.max:g}", axis)
        stage = Op(op.kind, op.line, axes=targets, feed=op.feed)
        seconds = op_duration(stage, position, self.profile)
        moves = self._velocities(stage, position, seconds)
        if not moves:
            return self.status()
        for axis, (velocity, accel) in moves.items():
            self._write_target(axis, dict(targets)[axis], velocity, accel)
        self.moving = tuple(moves)
        self._handshake(list(moves))
        started = time.monotonic()
        deadline = seconds * self.timing.deadline_factor + self.timing.deadline_slack
        status = self._wait(
            f"target not reached within {deadline:.1f} s (planned {seconds:.2f} s)",
            lambda s: all(s[a].statusword & cia402.TARGET_REACHED and not s[a].statusword & cia402.SET_POINT_ACK
                          for a in moves),
            deadline,
            next(iter(moves)),
        )
        self.motion_time += time.monotonic() - started
        self.moving = ()
        if self.measures:
            self._check_sensors({axis: abs(dict(targets)[axis] - position[axis]) for axis in moves})
        for axis in moves:
            target = dict(targets)[axis]
            window = self.profile.position_window(axis)
            if abs(status[axis].actual - target) > window + 1e-9:
                raise LinkError(
                    f"{axis} stopped at {status[axis].actual:.3f}, {status[axis].actual - target:+.3f} from its target "
                    f"{target:.3f} (window ±{window:g})", axis)
        return status

    def _write_target(self, axis: str, target: float, velocity: float, accel: float) -> None:
        """An axis' target, profile velocity and acceleration (one write where the map keeps them together)."""
        m = self.map
        counts = m.counts(axis, target)
        words = (m.to_words(counts) + m.to_words(m.counts(axis, velocity), False)
                 + m.to_words(m.counts(axis, accel), False))
        first = m.address(axis, "target")
        self.wrote = True
        self.written_target[axis] = counts  # before the write: a cut write must not look foreign
        if m.address(axis, "velocity") == first + 2 and m.address(axis, "acceleration") == first + 4:
            self.bus.write(first, words, axis)
        else:
            self.bus.write(first, words[0:2], axis)
            self.bus.write(m.address(axis, "velocity"), words[2:4], axis)
            self.bus.write(m.address(axis, "acceleration"), words[4:6], axis)

    def _handshake(self, moving: list[str]) -> dict[str, AxisStatus]:
        """The bit-4 edges of ``moving`` together, every set-point acknowledge waited for, bit 4 cleared."""
        for axis in moving:
            self._write_cw(axis, cia402.NEW_SET_POINT)
            self.set_points_sent += 1
        status = self._wait("waiting for the set-point acknowledge",
                            lambda s: all(s[a].statusword & cia402.SET_POINT_ACK for a in moving),
                            self.timing.step_timeout)
        for axis in moving:
            self._write_cw(axis, cia402.ENABLE_OPERATION)
        return status

    SAMPLES = 24  # force readings averaged at rest (the drives' noise and their 1 ‰ steps) …
    SAMPLES_AFTER = 6  # … and at the feed sent, for the trial's force (its noise averages over the trials)
    SAMPLE_TIME = 0.25  # s: the most the loop reads for, at rest, before it decides

    WATCH_EVERY = 4  # while it samples one torque register, every 4th poll reads and watches every drive

    def _read_force(self, axis: str, samples: int = SAMPLES):
        """The side roll's force at rest: the mean of ``samples`` readings of its torque register, with their
        spread and age.  Every ``WATCH_EVERY``-th poll, counted back from the last, reads and watches every
        drive as each wait does (a fault, a limit, a foreign write or a requested stop is seen within a few
        ms), so the last reading before the loop decides is a full poll; the others read the one register,
        which feeds the watchdog as well.  (The wait that ended the move before it was a full poll too.)"""
        from rbcnc.forming.control import Reading

        values: list[float] = []
        started = time.monotonic()
        address = self.map.address(axis, "torque")
        per = self.profile.link.force_per_permille[axis]
        watched = False  # the last poll read and watched every drive
        while len(values) < samples and time.monotonic() - started < self.SAMPLE_TIME and self.measures:
            watched = (samples - 1 - len(values)) % self.WATCH_EVERY == 0 or not self.single_reads
            if watched:
                force = self.check_drives()[axis].force
            else:
                try:
                    raw = self.map.signed16(self.bus.read(address, 1, axis)[0])
                except RefusedRequest:  # a rack that serves only whole blocks: every sample a full poll
                    self.single_reads = False
                    continue
                force = raw * per
                if abs(force) > self.profile.side_roll_force_kn * 1000.0:  # stopped as every poll would
                    self._forces({axis: AxisStatus(0, 0.0, 0, None, None, raw, force)})
            if force is not None:
                values.append(force)
        if values and not watched:  # stopped short (SAMPLE_TIME), after a single read: watch every drive now
            self.check_drives()
        if not values or not self.measures:
            return Reading(None)
        mean = sum(values) / len(values)
        if len(values) > 1 and mean != 0:
            variance = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
            spread = math.sqrt(variance / len(values)) / abs(mean)
        else:
            spread = 0.0 if len(values) > 1 else 1.0
        return Reading(mean, len(values), spread, time.monotonic() - started)

    def _close_loop(self, op: Op, index: int, position: dict) -> None:
        """The force loop at an adjustable move (forming/control.py): read the piece at the planned feed,
        send the controller's feed (journalled first, refused outside the band), read it again there."""
        from rbcnc.forming.control import Applied

        adjust = op.adjust
        assert adjust is not None and self.loop is not None
        planned = position[adjust.axis]
        reading = self._read_force(adjust.axis)
        correction = self.loop.decide(op.line, adjust.radius, planned, adjust.low, adjust.high, adjust.measure,
                                      reading)
        feed = correction.feed
        if not adjust.low - 1e-9 <= feed <= adjust.high + 1e-9:
            raise LinkError(f"refused: the force loop asked {adjust.axis}={feed:.3f}, outside its checked band "
                            f"{adjust.low:.3f} … {adjust.high:.3f} (this is a bug; please report it)", adjust.axis)
        if self.journal:
            self.journal.write(event="adjust", index=index, line=op.line, axis=adjust.axis,
                               samples=reading.samples, spread=round(reading.spread, 5), **correction.to_json())
        moved = abs(feed - planned) >= self.profile.rolls.accuracy / 2
        if moved:
            self._move(Op(canon.RAPID, op.line, axes=((adjust.axis, feed),)), ((adjust.axis, feed),), position, index)
            position[adjust.axis] = feed
        after = self._read_force(adjust.axis, self.SAMPLES_AFTER).force if moved else reading.force
        if after is not None:
            after = abs(after)  # "signed as the drive reports it" (drive-link v1.1): a trial keeps the magnitude
        if self.journal:
            self.journal.write(event="adjusted", index=index, line=op.line, axis=adjust.axis, feed=round(feed, 6),
                               force_after_N=None if after is None else round(after, 1))
        applied = Applied(index, op.line, adjust.axis, correction, after)
        self.applied.append(applied)
        self.sent_feeds[index] = {adjust.axis: feed}
        self.loop.rolled(op.line, adjust.radius, planned, feed, adjust.measure)
        if correction.corrected or not any(a.correction.reason == correction.reason for a in self.applied[:-1]):
            self.say(f"force loop (line {op.line}, {adjust.axis}): {correction.reason}")

    GAUGE_SAMPLES = 5  # gauge readings that must agree (within twice its accuracy) before one is taken

    def _read_gauge(self) -> float | None:
        """The gauge's radius at rest after a pass: the median of ``GAUGE_SAMPLES`` valid readings that agree
        (None, said, when it gives none or they scatter; a rack that refuses its registers has no gauge)."""
        gauge = self.profile.gauge
        if gauge is None or self.no_gauge:
            return None
        values: list[float] = []
        started = time.monotonic()
        while len(values) < self.GAUGE_SAMPLES and time.monotonic() - started < self.SAMPLE_TIME:
            radius = self._gauge_radius("this machine measures no radius; the passes run from the force")
            if self.no_gauge:
                return None
            self.check_drives()
            if radius is not None:
                values.append(radius)
            time.sleep(self.timing.poll)
        if not values:
            self.say("the gauge gave no valid reading after the pass (status bit 10 clear, or 0): the next pass "
                     "runs from the force")
            return None
        if max(values) - min(values) > 2 * gauge.accuracy:
            self.say(f"the gauge's readings scatter {min(values):.2f} … {max(values):.2f} mm, more than twice its "
                     f"accuracy ({gauge.accuracy:g} mm): the next pass runs from the force")
            return None
        return sorted(values)[len(values) // 2]

    def _gauge_radius(self, without: str) -> float | None:
        """One reading of the gauge's block: its radius when valid and not 0 (None: no reading).  A rack that
        refuses the registers has no gauge: said once with what follows (``without``), and ``no_gauge`` set."""
        gauge = self.profile.gauge
        assert gauge is not None
        try:
            words = self.bus.read(gauge.base, GAUGE_RADIUS + 2, "gauge")
        except RefusedRequest:
            self.no_gauge = True
            self.say(f"the drive rack refuses reads of the gauge's registers (link.bases.gauge): {without}")
            return None
        if not words[GAUGE_STATUS] & GAUGE_VALID:
            return None
        radius = self.map.from_words(words[GAUGE_RADIUS:GAUGE_RADIUS + 2]) / 1000.0
        return radius if radius > 0 else None

    def _answer(self, question):
        """The operator's answer to ``question()`` (None when the input ends), asked in a thread of its own
        while this one keeps polling the drives: an M0's Continue, a measured pass's radius."""
        answer: list = []
        answered = threading.Event()  # (not Thread.is_alive: a join cut short by a signal marks the thread
        self.answered = answered      # stopped while it still waits on the terminal)

        def ask() -> None:
            try:
                answer.append(question())
            except BaseException:  # noqa: BLE001 - an input that ends (EOF, an abort) answers nothing
                answer.append(None)
            finally:
                answered.set()

        asking = threading.Thread(target=ask, name="rbcnc-operator", daemon=True)
        asking.start()
        while not answered.is_set():
            self.check_drives()
            answered.wait(self.keepalive)
        return answer[0] if answer else None

    @property
    def operator_waiting(self) -> bool:
        """A question to the operator is still open (the run ended while it waited on the terminal)."""
        return self.answered is not None and not self.answered.is_set()

    def _take_up_loop(self, ops: list[Op], plan: StartPlan) -> None:
        """A resumed run's force loop as it stood at the stop: the measured passes the journal holds set the
        passes after them, as they would have in one run (a line that is not a measurement is said, and left
        out); a measured pass rolled whole before the stop but not yet measured is measured now (the gauge
        reads the piece where it stands)."""
        from rbcnc.forming.control import PassMeasure

        assert self.loop is not None
        done = []
        for index, op in enumerate(ops[:plan.first]):
            if op.adjust is None:
                continue
            line = plan.measured.get(index)
            taken = PassMeasure.from_json(line) if line is not None else None
            if line is not None and taken is None:
                self.say(f"the journal's measurement after operation {index} is not one rbcnc wrote: the passes "
                         "after it run from the force alone")
            planned = op.target(op.adjust.axis)
            if planned is None:
                continue
            done.append((op.line, op.adjust.radius, planned, plan.adjusted.get(index, planned), op.adjust.measure,
                         taken))
        self.loop.replay(done)
        last = ops[plan.first - 1]
        if last.kind == canon.FEED and self.loop.wants(last.line):  # rolled, not measured: the run died between
            self._measure_pass(last, plan.first - 1)

    def _measure_pass(self, op: Op, index: int) -> None:
        """After a measured pass: its radius from the gauge or the operator, journalled, for the next pass."""
        assert self.loop is not None and self.loop.rolling is not None
        aim = self.loop.rolling.aim
        if self.measure == "gauge" and self.profile.gauge is not None:
            radius, source = self._read_gauge(), "gauge"
        elif self.measure == "ask" and self.ask is not None:
            radius, source = self._answer(lambda: self.ask(op.line, aim)), "operator"
        else:
            self.loop.rolling = None
            return
        force = self.applied[-1].force_after if self.applied else None  # at the feed this pass was sent
        done = self.loop.took(radius, source, force)
        if self.journal:
            self.journal.write(event="measured", index=index, **done.to_json())

    def _execute(self, op: Op, position: dict, index: int) -> None:
        if op.kind in (canon.RAPID, canon.FEED, canon.CLAMP, canon.UNCLAMP):
            self._move(op, op.axes, position, index)
        elif op.kind == canon.HOME:  # side rolls first, then the lower roll and the clamp
            rolls, rest = home_stages(op)
            self._move(op, rolls, position, index)
            after = dict(position, **dict(rolls))
            self._move(op, rest, after, index)
        elif op.kind == canon.DWELL:
            end = time.monotonic() + (op.seconds or 0.0)
            while time.monotonic() < end:
                self.check_drives()
                time.sleep(min(self.keepalive, max(0.0, end - time.monotonic())))
        elif op.kind == canon.STOP:
            if op.optional:
                self.say(f"optional stop (M1) at line {op.line}: passed")
            elif self.interactive and self.confirm is not None:
                self.say(f"program stop (M0) at line {op.line}")
                if not self._hold(self.confirm):
                    raise LinkError(f"the operator ended the program at the M0 on line {op.line}")
            else:
                self.say(f"program stop (M0) at line {op.line}: not interactive, passed")
        elif op.kind == canon.MESSAGE:  # (MSG, …), and DEBUG and PRINT with their values
            self.say(f"{'message' if op.origin is None else op.origin} (line {op.line}): {op.message}")

    # ------------------------------------------------------------------ continuous passes
    def _held(self, ops: list[Op]) -> set[int]:
        """The operations the loop at the machine adjusts or measures: moves to rest, never streamed."""
        if self.loop is None:
            return set()
        return {index for index, op in enumerate(ops)
                if (op.adjust is not None and self.measures) or (op.kind == canon.FEED and self.loop.wants(op.line))}

    INLINE_STEP = 10.0  # mm of Z between two readings of the gauge along a continuous pass

    def _inline_loop(self, op: Op, z_from: float, forward: bool, feed: float):
        """The gauge's loop along the continuous pass ``op`` begins or goes on with (forming/inline.py); None on a
        machine whose gauge reads nothing along it, or whose profile lets no correction move a feed."""
        from rbcnc.forming.inline import InlineLoop

        gauge = self.profile.gauge
        if (gauge is None or self.no_gauge or self.measure != "gauge" or self.profile.correction_band <= 0
                or op.aim is None):
            self._inline = None
            return None
        if self._inline is None or self._inline.forward != forward or self._inline_end != z_from:
            self._inline = InlineLoop(z_from, forward, gauge.accuracy, self.profile.correction_band, gauge.chord)
            self._inline_plan = feed
            self._inline_read = z_from
        return self._inline

    def _gauge_along(self, loop, op: Op, index: int, z: float, sign: float, feed: float) -> bool:
        """Every ``INLINE_STEP`` mm of Z: the pinch's material noted, the gauge read (the material ``distance``
        back) and judged; True when a metre of the pass ended and the correction changed."""
        gauge = self.profile.gauge
        assert gauge is not None and op.aim is not None
        self._inline_end = z
        if abs(z - self._inline_read) < self.INLINE_STEP:
            return False
        self._inline_read = z
        loop.bending(z, op.aim.curvature)
        radius = self._gauge_radius("the continuous pass runs as planned")
        if self.no_gauge:
            return False
        at = z - sign * gauge.distance
        now = time.monotonic()
        loop.read(at, radius, now)
        update = loop.metre_passed(at, now)
        for text in loop.said:
            self.say(text)
        loop.said.clear()
        if update is None:
            return False
        loop.now_bending(z)
        if self.journal:
            self.journal.write(event="inline", index=index, line=op.line, **update.to_json())
        self.say(f"the gauge along the pass (line {op.line}): the metre to {update.at:.0f} mm read {update.readings} "
                 f"times, {100 * (update.bias - 1):+.2f} % of curvature off the aim; the feeds from here on corrected "
                 f"by {100 * (update.correction - 1):+.2f} % of their curvature")
        return True

    def _taken_up(self, ops: list[Op], first: int, z: float) -> int:
        """Where a resume takes up a continuous pass: the piece Z stands in (Z ran on past the pieces journalled
        while the pass streamed, and through its quick stop); the pieces it passed are journalled done as passed
        (their material went through the rolls)."""
        index = first
        while (index + 1 < len(ops) and ops[index].kind == canon.FEED and ops[index].blend
               and ops[index].target("Z") is not None):
            start = ops[index - 1].target("Z") if index and ops[index - 1].target("Z") is not None else z
            end = ops[index].target("Z")
            assert end is not None and start is not None
            if (end - start) * (end - z) > 1e-9:  # Z has not reached this piece's end: it is the one to go on with
                break
            if self.journal:
                self.journal.write(event="done", index=index, line=ops[index].line, kind=ops[index].kind,
                                   axes=dict(ops[index].axes), passed=True)
            index += 1
        return index

    def _done(self, index: int, op: Op) -> None:
        if self.journal:
            measured = {"forces": _rounded(self.last_force), "peak": _rounded(self.peak)} \
                if self.measures and self.peak else {}
            self.journal.write(event="done", index=index, line=op.line, kind=op.kind, axes=dict(op.axes), **measured)

    def _stream(self, ops: list[Op], start: int, end: int, monitor: Monitor, progress) -> None:
        """Run ``ops[start:end]`` (stream.streamed_run) with one set-point for Z, to the last piece's end at the
        slowest piece's velocity, and each piece's side-roll set-point sent as Z comes to it, timed to arrive as Z
        reaches the piece's end.  Every piece is checked first as every move is (limits, interlocks, travel),
        journalled as sent and done as Z passes it, and every poll watches every drive: a fault, a stop, a missed
        deadline or a position outside its window goes through the stop path as anywhere else."""
        m = self.map
        axes = self.profile.axes
        ahead = Monitor(self.profile)  # every piece checked before Z moves
        ahead.position.update(monitor.position)
        for index in range(start, end):
            problems = stream.checked(ahead.problems(ops[index]))
            if problems:
                self.index, self.op = index, ops[index]
                raise LinkError(f"refused: {problems[0].message}", problems[0].axis)
            for axis, target in ops[index].axes:
                if not (math.isfinite(target) and axes[axis].min - 1e-9 <= target <= axes[axis].max + 1e-9):
                    raise LinkError(f"refused: {axis}={target:g} is outside its travel {axes[axis].min:g} … "
                                    f"{axes[axis].max:g}", axis)
            ahead.apply(ops[index])
        vz = min(stream.z_velocity(op, axes["Z"].rate) for op in ops[start:end])
        vz = max(vz, 1.0 / m.scale["Z"])
        z_from = monitor.position["Z"]
        z_to = ops[end - 1].target("Z")
        assert z_to is not None
        sign = 1.0 if z_to > z_from else -1.0
        window = self.profile.position_window("Z")
        began = time.monotonic()
        planned = abs(z_to - z_from) / vz + vz / axes["Z"].accel
        deadline = began + planned * self.timing.deadline_factor + self.timing.deadline_slack

        def write(axis: str, target: float, velocity: float) -> None:
            self._write_target(axis, target, velocity, axes[axis].accel)

        side = "X2" if sign > 0 else "X1"  # the exit-side roll: the one that bends, the one the gauge corrects
        inline = self._inline_loop(ops[start], z_from, sign > 0, monitor.position[side])
        sent: dict[str, float] = {}  # the side-roll targets sent for the piece under way

        def commanded(op: Op) -> dict[str, float]:
            """The piece's side-roll targets: the plan's, the exit roll's corrected by the gauge along the pass."""
            found = {axis: target for axis, target in op.axes if axis != "Z"}
            if inline is not None and op.aim is not None:
                planned = found.get(side, self._inline_plan)
                found[side] = inline.feed(planned, op.aim.curvature, op.aim.feed_per_curvature,
                                          max(axes[side].min, 0.0), axes[side].max)
            return found

        def side_roll(op: Op, z_at: float, first: bool) -> list[str]:
            """The piece's side-roll set-points, timed to arrive as Z reaches the piece's end."""
            z_end = op.target("Z")
            assert z_end is not None
            seconds = abs(z_end - z_at) / vz + (vz / axes["Z"].accel if first else 0.0)
            targets = commanded(op)
            if inline is not None and targets != {a: t for a, t in op.axes if a != "Z"}:
                corrected = op._replace(axes=canon.ordered({**dict(op.axes), **targets}))
                problems = stream.checked(monitor.problems(corrected))
                if problems:
                    raise LinkError(f"refused: {problems[0].message}", problems[0].axis)
            sent.clear()
            moving = []
            for axis, target in targets.items():
                sent[axis] = target
                if abs(target - monitor.position[axis]) <= 1e-9:
                    continue
                distance = abs(target - monitor.position[axis])
                velocity = axes[axis].rate if seconds <= 0 else min(axes[axis].rate, distance / seconds)
                write(axis, target, max(velocity, 1.0 / m.scale[axis]))
                moving.append(axis)
            return moving

        travel = {axis: 0.0 for axis in stream.SIDE}  # how far each side roll moves over the run (its sensor check)
        at = dict(monitor.position)
        for op in ops[start:end]:
            for axis, target in op.axes:
                if axis in travel:
                    travel[axis] += abs(target - at[axis])
                    at[axis] = target
        first_op = ops[start]
        self.index, self.op = start, first_op
        if self.journal:
            self.journal.write(event="sent", index=start, line=first_op.line, kind=first_op.kind,
                               axes=dict(first_op.axes), streamed=end - start)
        self.peak = {}
        write("Z", z_to, vz)
        rolls = side_roll(first_op, z_from, True)
        self.moving = ("Z", *rolls)
        self._handshake(["Z", *rolls])
        for index in range(start, end):
            op = ops[index]
            self.index, self.op = index, op
            z_end = op.target("Z")
            assert z_end is not None
            last = index == end - 1

            def reached(s: dict[str, AxisStatus], rolls: list[str], z_end: float = z_end, last: bool = last) -> bool:
                if any(not s[a].statusword & cia402.TARGET_REACHED or s[a].statusword & cia402.SET_POINT_ACK
                       for a in rolls):
                    return False
                if last:
                    return bool(s["Z"].statusword & cia402.TARGET_REACHED)
                return (s["Z"].actual - z_end) * sign >= -window

            what = (f"the continuous pass did not reach the end of line {op.line}'s piece within "
                    f"{planned * self.timing.deadline_factor + self.timing.deadline_slack:.1f} s (planned {planned:.2f} s)")
            while True:
                status = self.status()
                self._polled(status)
                if inline is not None and op.aim is not None and self._gauge_along(inline, op, index, status["Z"].actual,
                                                                                   sign, status[side].actual):
                    retarget = commanded(op)  # the correction changed: the exit roll's set-point for this piece again
                    if abs(retarget.get(side, sent.get(side, 0.0)) - sent.get(side, retarget.get(side, 0.0))) > 1e-6:
                        monitor.position[side] = status[side].actual
                        rolls = side_roll(op, status["Z"].actual, False)
                        if rolls:
                            self._handshake(rolls)
                        continue
                if reached(status, rolls):
                    break
                if time.monotonic() > deadline:
                    raise LinkError(f"{what}: not within {max(0.0, deadline - began):.2f} s", "Z")
                time.sleep(self.timing.poll)
            for axis in rolls:
                if abs(status[axis].actual - sent[axis]) > self.profile.position_window(axis) + 1e-9:
                    raise LinkError(f"{axis} stopped at {status[axis].actual:.3f}, "
                                    f"{status[axis].actual - sent[axis]:+.3f} from its target {sent[axis]:.3f} "
                                    f"(window ±{self.profile.position_window(axis):g})", axis)
            rolled = op._replace(axes=canon.ordered({**dict(op.axes), **sent})) if sent else op
            plan = op.target(side)
            if inline is not None and side in sent and abs(sent[side] - (self._inline_plan if plan is None else plan)) > 1e-9:
                self.sent_feeds[index] = {side: sent[side]}  # the gauge along the pass moved it off the plan
                if self.journal:
                    self.journal.write(event="inline_feed", index=index, line=op.line, axis=side,
                                       feed=round(sent[side], 6))
            if plan is not None:
                self._inline_plan = plan
            monitor.apply(rolled)
            self._done(index, rolled)
            if progress is not None:
                progress(index, op)
            if not last:
                following = ops[index + 1]
                self.index, self.op = index + 1, following
                if self.journal:
                    self.journal.write(event="sent", index=index + 1, line=following.line, kind=following.kind,
                                       axes=dict(following.axes))
                self.peak = {}
                rolls = side_roll(following, status["Z"].actual, False)
                if rolls:
                    self._handshake(rolls)
        self.motion_time += time.monotonic() - began
        self.moving = ()
        if self.measures:
            self._check_sensors(travel)
        if abs(status["Z"].actual - z_to) > window + 1e-9:
            raise LinkError(f"Z stopped at {status['Z'].actual:.3f}, {status['Z'].actual - z_to:+.3f} from its target "
                            f"{z_to:.3f} (window ±{window:g})", "Z")

    # ------------------------------------------------------------------ the run
    def run(self, ops: list[Op], plan: StartPlan | None = None, progress=None) -> None:
        """Check the drives, enable them and execute ``ops`` from ``plan.first``.
        Every way out that is not the program's end goes through the stop path
        and raises LinkError (``signal`` set when a signal ended it)."""
        plan = plan or StartPlan()
        previous = {}
        in_main = threading.current_thread() is threading.main_thread()
        if self.handle_signals and in_main:
            for signum in SIGNALS:
                try:
                    previous[signum] = signal.signal(signum, self._on_signal)
                except (OSError, ValueError):  # a signal this system does not let a process catch
                    continue
        atexit.register(self._at_exit)
        self.running = True
        with held_off(freeze=True):  # no collection pauses this process while the drives' watchdog waits on it
            try:
                self._run(ops, plan, progress)
            except BaseException as exc:  # noqa: BLE001 - every way out stops the machine first
                self.stopping = True
                raise self._failed(exc) from None
            finally:
                self.running = False
                self._stop_keeper()
                self.bus.close()
                if self.journal is not None:
                    self.journal.close()
                atexit.unregister(self._at_exit)
                for signum, handler in previous.items():
                    signal.signal(signum, handler)

    def _failed(self, exc: BaseException) -> LinkError:
        """Through the stop path, then the error to report."""
        signum = exc.signum if isinstance(exc, Interrupted) else None
        if isinstance(exc, LinkError):
            error = exc
        elif isinstance(exc, JournalError):
            error = LinkError(f"{exc}; the machine was stopped first") if self.wrote else StartRefused(f"{exc}; nothing was sent")
        elif isinstance(exc, Interrupted):
            error = LinkError(str(exc))
        elif isinstance(exc, OSError):  # the output (a closed pipe) or the terminal
            error = LinkError(f"the run's output could not be written ({exc.strerror or exc})")
        elif isinstance(exc, KeyboardInterrupt):
            error, signum = LinkError(describe_signal(signal.SIGINT)), signal.SIGINT
        else:
            error = LinkError(f"internal error: {type(exc).__name__}: {exc} (this is a bug; please report it)")
            error.bug = True
        if isinstance(error, StartRefused) and not self.wrote:
            error.sent = False
            error.index = None
            return error
        reason = str(error)
        error.quick_stopped = self._stop(reason, error.axis, signum)
        error.unconfirmed = list(self.unconfirmed)
        error.not_taken = list(self.not_taken)
        error.stop_states = dict(self.stop_states)
        error.signal = signum
        error.sent = self.set_points_sent > 0
        error.index = self.index
        error.op = self.op
        return error

    def _run(self, ops: list[Op], plan: StartPlan, progress) -> None:
        try:
            self.bus.connect()
            status, faulted = self._read_start(plan)
        except StartRefused:
            raise
        except LinkError as exc:
            refused = StartRefused(f"{exc}; nothing was sent", exc.axis, exc.detail)
            raise refused from None
        self.start_status = status
        position = {axis: status[axis].actual for axis in AXES}
        self._recheck(ops, plan, position)
        if plan.journal_path is not None:
            self.journal = Journal.append_to(plan.journal_path) if plan.append else Journal.create(plan.journal_path)
            self.journal.write(event="resume" if plan.append else "start", moves=len(ops), first=plan.first,
                               endpoint=str(self.bus.endpoint), positions=position, pid=os.getpid(), **plan.header)
        self._arm_watchdog()
        self._start_keeper()  # (armed already by _arm_watchdog where the drives took their watchdogs)
        self._reset_faults(faulted)
        self.enable()
        monitor = Monitor(self.profile)
        monitor.position.update(position)
        if plan.first and self.loop is not None:
            self._take_up_loop(ops, plan)
        held = self._held(ops)
        index = self._taken_up(ops, plan.first, monitor.position["Z"]) if plan.first else plan.first
        while index < len(ops):
            op = ops[index]
            self.index, self.op = index, op
            if self.stop_requested is not None:
                raise LinkError(self.stop_requested)
            end = stream.streamed_run(ops, index, monitor.position["Z"], self.profile.axes["Z"].rate, held)
            if end > index:  # a continuous pass: Z's one set-point, the side roll's streamed ahead of it
                self._stream(ops, index, end, monitor, progress)
                index = end
                continue
            problems = monitor.problems(op)
            if problems:
                raise LinkError(f"refused: {problems[0].message}", problems[0].axis)
            if op.axes and self.journal:
                self.journal.write(event="sent", index=index, line=op.line, kind=op.kind, axes=dict(op.axes))
            self.peak = {}
            self._execute(op, monitor.position, index)
            monitor.apply(op)
            if op.adjust is not None and self.loop is not None and self.measures:
                self._close_loop(op, index, monitor.position)
            elif self.loop is not None and op.kind == canon.FEED and self.loop.wants(op.line):
                self._measure_pass(op, index)
            self._done(index, op)
            if progress is not None:
                progress(index, op)
            if op.kind == canon.END:
                break
            index += 1
        self._finish()
        if self.measures and not self.heard_torque:
            self.say("the drives reported no torque through the whole run (every reading 0): this machine measured "
                     "no force; check link.offsets.torque, or the drives' torque objects")
        if self.journal:
            self.journal.write(event="end", moves=len(ops), drives=self.profile.link.end_state)
