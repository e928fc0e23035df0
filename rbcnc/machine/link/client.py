"""Streaming the canon to CiA 402 drives over Modbus TCP (drive-link.md).

Before motion every drive is brought to *operation enabled*; a drive in fault
or one that does not answer stops the start, named.  Each operation's axes get
their set-points (target, velocity, acceleration) first and their bit-4 edges
together, with velocities scaled so that they arrive together; the link waits
for every set-point acknowledge, then for target reached within a deadline
derived from the planned duration, watching every drive's statusword
throughout, and checks each position against the axis' window.  Any fault,
lost connection, silent drive, missed deadline or position error: quick stop
to every axis still reachable, no further set-point, and a LinkError naming
the block, its line and the axis.  Every completed operation is journalled,
flushed and fsynced, as it happens.  No set-point outside an axis' travel is
ever written, whatever the canon says.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass

from rbcnc import canon
from rbcnc.canon import AXES, Op

from ..profile import MachineProfile
from ..safety import Monitor
from ..sim import op_duration
from . import cia402
from .registers import RegisterMap

POLL_S = 0.0005
STEP_TIMEOUT_S = 2.0  # for each state change and each acknowledge
DEADLINE_FACTOR = 2.0  # target reached within this x the planned duration …
DEADLINE_SLACK_S = 1.0  # … plus this


class LinkError(Exception):
    """The link stopped (or never started); ``str`` is the operator's message."""

    def __init__(self, message: str, axis: str | None = None, op: Op | None = None, index: int | None = None):
        super().__init__(message)
        self.axis = axis
        self.op = op
        self.index = index  # the operation it stopped at; None: before any was started
        self.quick_stopped: list[str] = []


class RefusedRequest(LinkError):
    """The server answered with a Modbus exception (it is there, but said no)."""


@dataclass(frozen=True, slots=True)
class Endpoint:
    host: str
    port: int
    unit: int | None


def parse_url(url: str) -> Endpoint:
    match = re.fullmatch(r"modbus://(\[[^\]]+\]|[^:/\[\]]+)(?::(\d+))?(?:/(\d+))?/?", url.strip())
    if not match:
        raise ValueError(f"{url!r} is not modbus://HOST:PORT[/UNIT]")
    host = match.group(1).strip("[]")
    port = int(match.group(2) or 502)
    unit = int(match.group(3)) if match.group(3) else None
    if not 0 < port < 65536 or (unit is not None and not 0 <= unit <= 255):
        raise ValueError(f"{url!r}: port 1 … 65535, unit 0 … 255")
    return Endpoint(host, port, unit)


class Journal:
    """One JSON line per event, flushed and fsynced as it is written."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.handle = open(path, "w", encoding="utf-8")

    def write(self, **record) -> None:
        record.setdefault("t", round(time.time(), 6))
        self.handle.write(json.dumps(record, sort_keys=False) + "\n")
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def close(self) -> None:
        self.handle.close()


class Bus:
    """Register reads and writes, every failure a LinkError."""

    def __init__(self, endpoint: Endpoint, regmap: RegisterMap, timeout: float = 0.5) -> None:
        import logging

        from pymodbus.client import ModbusTcpClient

        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # the link reports failures itself

        self.map = regmap
        self.client = ModbusTcpClient(endpoint.host, port=endpoint.port, timeout=timeout, retries=0, reconnect_delay=0)
        self.endpoint = endpoint
        self.alive = True

    def connect(self) -> None:
        if not self.client.connect():
            self.alive = False
            raise LinkError(f"cannot connect to {self.endpoint.host}:{self.endpoint.port}: is the drive rack on?")

    def close(self) -> None:
        self.client.close()

    def _call(self, what: str, axis: str | None, func, *args, **kwargs):
        try:
            response = func(*args, device_id=self.map.unit, **kwargs)
        except Exception as exc:  # pymodbus raises ConnectionException, ModbusIOException, …
            self.alive = False
            raise LinkError(f"{what}: no answer ({type(exc).__name__}: {exc})", axis) from None
        if response is None or response.isError():
            raise RefusedRequest(f"{what}: the drive answered with an error ({response})", axis)
        return response

    def read(self, first: int, count: int, axis: str | None = None) -> list[int]:
        return self._call(f"reading registers {first}…{first + count - 1}", axis, self.client.read_holding_registers, first, count=count).registers

    def write(self, address: int, values: list[int], axis: str | None = None) -> None:
        self._call(f"writing register {address}", axis, self.client.write_registers, address, [v & 0xFFFF for v in values])


@dataclass(slots=True)
class AxisStatus:
    statusword: int
    actual: float
    error_code: int


class DriveLink:
    """Runs the canon on the drives."""

    def __init__(self, profile: MachineProfile, endpoint: Endpoint, journal: Journal | None = None,
                 interactive: bool = False, confirm=None, say=None) -> None:
        self.profile = profile
        self.map = RegisterMap.of(profile, endpoint.unit)
        self.bus = Bus(endpoint, self.map)
        self.journal = journal
        self.plans = self.map.read_plans()
        self.plan_level = 0
        self.interactive = interactive
        self.confirm = confirm
        self.say = say or (lambda text: None)
        self.set_points_sent = 0
        self.motion_time = 0.0  # wall time spent waiting for motion to finish

    # ------------------------------------------------------------------ status
    def _image(self) -> dict[int, int]:
        """The status registers of every axis; a server that refuses a read plan
        gets the next, finer one (and an axis that still refuses is named)."""
        while True:
            image: dict[int, int] = {}
            try:
                for first, count, axis in self.plans[self.plan_level]:
                    for offset, value in enumerate(self.bus.read(first, count, axis)):
                        image[first + offset] = value
                return image
            except RefusedRequest:
                if self.plan_level == len(self.plans) - 1:
                    raise
                self.plan_level += 1

    def status(self) -> dict[str, AxisStatus]:
        m = self.map
        image = self._image()
        found = {}
        for axis in AXES:
            actual_at = m.address(axis, "actual")
            found[axis] = AxisStatus(
                image[m.address(axis, "statusword")],
                m.units(axis, m.from_words([image[actual_at], image[actual_at + 1]])),
                image[m.address(axis, "error_code")],
            )
        return found

    def _check_faults(self, status: dict[str, AxisStatus]) -> None:
        for axis, axis_status in status.items():
            if cia402.is_fault(axis_status.statusword):
                raise LinkError(f"drive {axis} is in fault (error code 0x{axis_status.error_code:04X})", axis)

    def _wait(self, what: str, test, timeout: float, axis: str | None = None) -> dict[str, AxisStatus]:
        deadline = time.monotonic() + timeout
        while True:
            status = self.status()
            self._check_faults(status)
            if test(status):
                return status
            if time.monotonic() > deadline:
                raise LinkError(f"{what}: not within {timeout:.2f} s", axis)
            time.sleep(POLL_S)

    # ------------------------------------------------------------------ enable
    def enable(self) -> dict[str, AxisStatus]:
        self.bus.connect()
        m = self.map
        try:
            status = self.status()
        except LinkError as exc:
            raise LinkError(f"the drives do not answer at {self.bus.endpoint.host}:{self.bus.endpoint.port}: {exc}") from None
        self._check_faults(status)
        for axis in AXES:
            self.bus.write(m.address(axis, "mode"), [cia402.PROFILE_POSITION], axis)
        for word, state in ((cia402.SHUTDOWN, cia402.READY_TO_SWITCH_ON), (cia402.SWITCH_ON, cia402.SWITCHED_ON),
                            (cia402.ENABLE_OPERATION, cia402.OPERATION_ENABLED)):
            for axis in AXES:
                if status[axis].statusword & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                    self.bus.write(m.address(axis, "controlword"), [word], axis)
            status = self._wait(
                f"bringing the drives to {cia402.state_name(state)}",
                lambda s, state=state: all(
                    s[a].statusword & cia402.STATE_MASK in (state, cia402.OPERATION_ENABLED) for a in AXES),
                STEP_TIMEOUT_S,
            )
        for axis in AXES:
            if status[axis].statusword & cia402.STATE_MASK != cia402.OPERATION_ENABLED:
                raise LinkError(f"drive {axis} did not reach operation enabled ({cia402.state_name(status[axis].statusword)})", axis)
        return status

    def quick_stop(self) -> list[str]:
        """Quick stop to every axis still reachable; the axes it reached."""
        reached = []
        if not self.bus.alive:
            return reached
        for axis in AXES:
            try:
                self.bus.write(self.map.address(axis, "controlword"), [cia402.QUICK_STOP], axis)
                reached.append(axis)
            except LinkError:
                break  # the connection is gone: the others cannot be reached either
        return reached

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
            velocity = (accel * seconds - math.sqrt(accel * accel * seconds * seconds - 4 * accel * distance)) / 2
            floor = 1.0 / self.map.scale[axis]  # never a velocity that rounds to 0 counts/s
            out[axis] = (min(max(velocity, floor), rate), accel)
        return out

    def _move(self, op: Op, targets: tuple, position: dict, index: int) -> dict[str, AxisStatus]:
        m = self.map
        for axis, target in targets:
            limits = self.profile.axes[axis]
            if not limits.min - 1e-9 <= target <= limits.max + 1e-9:
                raise LinkError(f"refused: {axis}={target:g} is outside its travel {limits.min:g} … {limits.max:g}", axis)
        stage = Op(op.kind, op.line, axes=targets, feed=op.feed)
        seconds = op_duration(stage, position, self.profile)
        moves = self._velocities(stage, position, seconds)
        if not moves:
            return self.status()
        for axis, (velocity, accel) in moves.items():
            target = dict(targets)[axis]
            words = (m.to_words(m.counts(axis, target)) + m.to_words(m.counts(axis, velocity), False)
                     + m.to_words(m.counts(axis, accel), False))
            first = m.address(axis, "target")
            if m.address(axis, "velocity") == first + 2 and m.address(axis, "acceleration") == first + 4:
                self.bus.write(first, words, axis)
            else:
                self.bus.write(first, words[0:2], axis)
                self.bus.write(m.address(axis, "velocity"), words[2:4], axis)
                self.bus.write(m.address(axis, "acceleration"), words[4:6], axis)
        for axis in moves:  # the bit-4 edges together
            self.bus.write(m.address(axis, "controlword"), [cia402.NEW_SET_POINT], axis)
            self.set_points_sent += 1
        self._wait("waiting for the set-point acknowledge",
                   lambda s: all(s[a].statusword & cia402.SET_POINT_ACK for a in moves), STEP_TIMEOUT_S)
        for axis in moves:
            self.bus.write(m.address(axis, "controlword"), [cia402.ENABLE_OPERATION], axis)
        started = time.monotonic()
        deadline = seconds * DEADLINE_FACTOR + DEADLINE_SLACK_S
        status = self._wait(
            f"waiting for target reached (planned {seconds:.2f} s)",
            lambda s: all(s[a].statusword & cia402.TARGET_REACHED and not s[a].statusword & cia402.SET_POINT_ACK
                          for a in moves),
            deadline,
            next(iter(moves)),
        )
        self.motion_time += time.monotonic() - started
        for axis in moves:
            target = dict(targets)[axis]
            window = self.profile.position_window(axis)
            if abs(status[axis].actual - target) > window + 1e-9:
                raise LinkError(
                    f"{axis} stopped at {status[axis].actual:.3f}, {status[axis].actual - target:+.3f} from its target "
                    f"{target:.3f} (window ±{window:g})", axis)
        return status

    def _execute(self, op: Op, position: dict, index: int) -> None:
        if op.kind in (canon.RAPID, canon.FEED, canon.CLAMP, canon.UNCLAMP):
            self._move(op, op.axes, position, index)
        elif op.kind == canon.HOME:  # side rolls first, then the lower roll and the clamp
            rolls = tuple((a, v) for a, v in op.axes if a in ("X1", "X2"))
            rest = tuple((a, v) for a, v in op.axes if a not in ("X1", "X2"))
            self._move(op, rolls, position, index)
            after = dict(position, **dict(rolls))
            self._move(op, rest, after, index)
        elif op.kind == canon.DWELL:
            end = time.monotonic() + (op.seconds or 0.0)
            while time.monotonic() < end:
                self._check_faults(self.status())
                time.sleep(min(0.05, max(0.0, end - time.monotonic())))
        elif op.kind == canon.STOP:
            if op.optional:
                self.say(f"optional stop (M1) at line {op.line}: passed")
            elif self.interactive and self.confirm is not None:
                self.say(f"program stop (M0) at line {op.line}")
                if not self.confirm():
                    raise LinkError(f"the operator ended the program at the M0 on line {op.line}")
            else:
                self.say(f"program stop (M0) at line {op.line}: not interactive, passed")
        elif op.kind == canon.MESSAGE:
            self.say(f"message (line {op.line}): {op.message}")

    def run(self, ops: list[Op], progress=None) -> None:
        """Enable the drives and execute ``ops``; LinkError on any failure (after the quick stop)."""
        monitor = Monitor(self.profile)
        try:
            status = self.enable()
        except LinkError as exc:
            exc.quick_stopped = self.quick_stop() if self.bus.alive else []
            self.bus.close()
            raise
        monitor.position.update({axis: status[axis].actual for axis in AXES})
        if self.journal:
            self.journal.write(event="start", moves=len(ops), endpoint=f"{self.bus.endpoint.host}:{self.bus.endpoint.port}")
        index = -1
        op = None
        try:
            for index, op in enumerate(ops):
                problems = monitor.problems(op)
                if problems:
                    raise LinkError(f"refused: {problems[0].message}", problems[0].axis)
                self._execute(op, monitor.position, index)
                monitor.apply(op)
                if self.journal:
                    self.journal.write(event="done", index=index, line=op.line, kind=op.kind, axes=dict(op.axes))
                if progress is not None:
                    progress(index, op)
                if op.kind == canon.END:
                    break
        except LinkError as exc:
            stopped = self.quick_stop()
            exc.op, exc.index, exc.quick_stopped = op, max(index, 0), stopped
            if self.journal:
                self.journal.write(event="stopped", index=index, line=op.line if op else None, axis=exc.axis,
                                   reason=str(exc), quick_stop=stopped)
            raise
        finally:
            self.bus.close()
        if self.journal:
            self.journal.write(event="end", moves=index + 1)
