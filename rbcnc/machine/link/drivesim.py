"""A simulated drive rack: a Modbus TCP server (mbap) with one CiA 402 drive
per axis behind the machine profile's register map.

Each drive runs the CiA 402 state machine (shutdown, switch on, enable
operation, quick stop, fault and fault reset) and profile-position mode with
the bit-4 / bit-12 set-point handshake, and moves its axis on a trapezoidal
profile at the commanded velocity and acceleration, ``speedup`` times faster
than real time; a target past the axis' travel stops at the limit with
statusword bit 11 (internal limit) set.  Faults for tests and demonstrations: ``--fault X2:3`` faults
X2 half-way through its third set-point (``X2:0`` from power-up);
``--position-error X1:2:0.5`` makes X1's second set-point end 0.5 units off;
``--position X1=10`` starts X1 elsewhere.  A drive keeps its position through
quick stop, fault and fault reset, as a drive with an absolute encoder does.
``--log FILE`` writes one JSON line per write request (wall-clock time, the
client connection it came from, and each object it set, decoded: a 32-bit
object written whole is logged as its whole value), so a test can see what
reached the drives and in which order.

Each drive has the communication watchdog of drive-link v1.1 (profile
``link.offsets.watchdog``): a time in ms written there arms it for the
connection that wrote it, every request on that connection feeds it, and when
that connection is silent for longer (the master killed, frozen or cut off)
the drive quick-stops and faults with 0x8130, as CiA 402's abort connection
option code 3 asks.  The watchdog runs on wall-clock time, whatever the
speedup: it watches the master, not the motion.  Time in which the simulator
itself did not run (a loaded machine) is not counted as the master's silence:
its requests may be waiting unread.

Each drive reports its torque actual value (drive-link v1.1, where the
profile maps ``torque``), in ‰ of its rated torque as the profile's
``link.force_per_permille`` reads it.  With a piece in the rolls
(``--material``, ``--section``, ``--yield-factor``: :class:`Piece`) the side
rolls read the force the plant's physics needs at their feed for that piece
— the simulator's own plant, not the compiler's prior — the upper roll the
torque that drives the bend, the clamp its force; every reading carries
noise (``--force-noise``, ‰).  A side roll that touches nothing reads 0 ±
noise.
"""

from __future__ import annotations

import asyncio
import json
import math
import random
import time
from dataclasses import dataclass, field

from rbcnc.canon import AXES

from ..motion import start_position, trapezoid_position, trapezoid_time
from ..profile import GAUGE_RADIUS, GAUGE_STATUS, GAUGE_VALID, MachineProfile
from . import cia402, mbap
from .registers import RegisterMap

DEFAULT_FAULT_CODE = 0x8611  # CiA 402: following error
LIFE_GUARD = 0x8130  # CiA 402: life guard or heartbeat error (the communication watchdog expired)
READ, WRITE = 3, 16  # the function codes access() is told (a write of one register is a write too)
WATCH_EVERY = 0.005  # s between the watchdog's looks at the connections
STALL = 0.02  # s: a look this much later than due means this process stood still (a loaded machine)


@dataclass(slots=True)
class FaultPlan:
    axis: str
    set_point: int  # 0: faulted from power-up
    code: int = DEFAULT_FAULT_CODE


@dataclass(slots=True)
class OffsetPlan:
    axis: str
    set_point: int
    offset: float  # axis units


def parse_fault(text: str) -> FaultPlan:
    parts = text.split(":")
    if len(parts) not in (2, 3) or parts[0].upper() not in AXES:
        raise ValueError(f"--fault {text!r}: write AXIS:N or AXIS:N:CODE, e.g. X2:3 or X2:3:0x7500")
    code = int(parts[2], 0) if len(parts) == 3 else DEFAULT_FAULT_CODE
    return FaultPlan(parts[0].upper(), int(parts[1]), code)


def parse_offset(text: str) -> OffsetPlan:
    parts = text.split(":")
    if len(parts) != 3 or parts[0].upper() not in AXES:
        raise ValueError(f"--position-error {text!r}: write AXIS:N:OFFSET, e.g. X1:2:0.5")
    return OffsetPlan(parts[0].upper(), int(parts[1]), float(parts[2]))


class Piece:
    """The profile in the rolls, as the rack's torque readings see it: the plant's force for a feed."""

    def __init__(self, profile: MachineProfile, material: str, section: str, yield_factor: float = 1.0,
                 noise: float = 2.0, seed: int | None = None) -> None:
        import numpy as np

        from rbcnc.forming.materials import material as library_material
        from rbcnc.forming.plant import plant_for
        from rbcnc.forming.sections import parse_section

        self.material = library_material(material)
        self.section = parse_section(section)
        self.yield_factor = yield_factor
        plant = plant_for(profile.rolls, self.section, self.material, profile.side_roll_stiffness, yield_factor)
        self.feeds = np.linspace(0.0, max(profile.axes["X1"].max, profile.axes["X2"].max) * 1.05, 800)
        states = [plant.state(float(d)) for d in self.feeds]
        self.side_force = np.array([st.side_roll_force for st in states])  # N
        self.finished = np.array([st.finished_curvature for st in states])  # 1/mm, after springback
        self.drive_torque = np.array([st.drive_force * profile.rolls.upper_diameter / 2 / 1000 for st in states])  # N·m
        self.np = np

    def side_roll(self, feed: float) -> float:
        return float(self.np.interp(feed, self.feeds, self.side_force)) if feed > 0 else 0.0

    def drive(self, feed: float) -> float:
        return float(self.np.interp(feed, self.feeds, self.drive_torque)) if feed > 0 else 0.0

    def finished_radius(self, feed: float) -> float | None:
        """mm the piece springs back to from ``feed`` (None: straight)."""
        kappa = float(self.np.interp(feed, self.feeds, self.finished)) if feed > 0 else 0.0
        return 1.0 / kappa if kappa > 0 else None


class Track:
    """What the rolls did to the piece, for the gauge: the largest exit-side feed each millimetre of material
    took at the pinch (Z is the material coordinate there; a forward pass leaves on the X2 side)."""

    def __init__(self, low: float, high: float) -> None:
        import numpy as np

        self.np = np
        self.low = low
        self.feed = np.zeros(int(high - low) + 1)
        self.z: float | None = None
        self.forward = True

    def follow(self, z: float, feeds: dict[str, float], clamped: bool) -> None:
        if self.z is None or z == self.z:
            self.z = z
            return
        self.forward = z > self.z
        side = feeds["X2" if self.forward else "X1"]
        if clamped and side > 0:
            a, b = sorted((self.z, z))
            i, j = int(math.floor(a - self.low)), int(math.ceil(b - self.low)) + 1
            segment = self.feed[max(i, 0):max(j, 0)]
            self.np.maximum(segment, side, out=segment)
        self.z = z

    def under(self, distance: float, chord: float) -> tuple[float, float] | None:
        """The feeds (lowest, highest) the material under the gauge took: ``distance`` downstream of the pinch,
        over ``chord``; None before any pass, or where some of it was not bent."""
        if self.z is None:
            return None
        centre = self.z - distance if self.forward else self.z + distance
        i, j = int(round(centre - chord / 2 - self.low)), int(round(centre + chord / 2 - self.low)) + 1
        if i < 0 or j > len(self.feed):
            return None
        window = self.feed[i:j]
        if not len(window) or float(window.min()) <= 0:
            return None
        return float(window.min()), float(window.max())


CLAMPED_KN = 0.5  # the clamp holds the piece from this force on: the side rolls then bend it


@dataclass(slots=True)
class Drive:
    axis: str
    position: float = 0.0  # axis units
    state: int = cia402.SWITCH_ON_DISABLED
    controlword: int = 0
    mode: int = 0
    ack: bool = False
    reached: bool = True
    error_code: int = 0
    set_points: int = 0
    move: tuple | None = None  # (t0, p0, p1, v, a, duration)
    fault_at: float | None = None  # sim time at which the running move faults
    plans: list = field(default_factory=list)
    limited: bool = False  # the last target lay past the axis' software limits
    watchdog: float = 0.0  # s; 0 = off (power-up)
    watched: str | None = None  # the connection that armed it

    def statusword(self) -> int:
        word = self.state
        if self.limited:
            word |= cia402.INTERNAL_LIMIT
        if self.reached:
            word |= cia402.TARGET_REACHED
        if self.ack:
            word |= cia402.SET_POINT_ACK
        return word


class DriveRack:
    """The drives and their registers; ``access`` is pymodbus' device action."""

    def __init__(self, profile: MachineProfile, speedup: float = 1.0, faults=(), offsets=(), strict: bool = False,
                 positions=None, log=None, piece: Piece | None = None, noise: float = 2.0, seed: int | None = None,
                 stuck=(), deaf=()) -> None:
        self.map = RegisterMap.of(profile)
        self.deaf = set(deaf)  # axes that answer a quick stop and do not take it (a write rewritten on its way)
        self.stuck = set(stuck)  # axes whose torque reading freezes at its first value past 10 ‰ (a stuck sensor)
        self.piece = piece
        self.noise = noise  # ‰ of rated torque, one sigma
        self.random = random.Random(seed)
        self.strict = strict  # refuse reads of anything but the readable CiA 402 objects
        self.readable: set[int] = set()
        for axis in AXES:  # the read-only objects and the read-write ones the link reads back
            for name, count in self.map.status_objects + RegisterMap.WRITTEN + (("watchdog", 1),) * self.map.has("watchdog"):
                self.readable.update(range(self.map.address(axis, name), self.map.address(axis, name) + count))
        self.profile = profile
        self.speedup = speedup
        self.started = time.monotonic()
        self.drives = {axis: Drive(axis) for axis in AXES}
        for axis, value in {**start_position(profile), **(positions or {})}.items():
            self.drives[axis].position = value
        self.log = log  # a text file, or None
        self.peer = "?"  # the connection the request being served came from
        self.heard: dict[str, float] = {}  # connection -> wall-clock (monotonic) time of its last request
        self.looked = time.monotonic()  # the watchdog's last look
        self.stalled = 0.0  # s: the longest this process stood still between two looks (said when a watchdog fires)
        for plan in faults:
            self.drives[plan.axis].plans.append(plan)
            if plan.set_point == 0:
                drive = self.drives[plan.axis]
                drive.state, drive.error_code = cia402.FAULT, plan.code
        for plan in offsets:
            self.drives[plan.axis].plans.append(plan)
        # every axis' whole block is served (a client may read all 32 registers of a block)
        top = max(self.map.bases[a] + profile.link.block_size for a in AXES)
        top = max(top, max(self.map.address(a, name) + 2 for a in AXES for name in self.map.offsets))
        self.gauge = profile.gauge  # a radius meter downstream of the rolls (drive-link v1.1), served with a piece
        if self.gauge is not None:
            top = max(top, self.gauge.base + GAUGE_RADIUS + 2)
            self.readable.update(range(self.gauge.base, self.gauge.base + GAUGE_RADIUS + 2))
        z_axis = profile.axes["Z"]
        self.track = Track(z_axis.min, z_axis.max) if piece is not None else None
        self.size = top
        self.unit = self.map.unit
        self.registers = [0] * top

    def now(self) -> float:
        return (time.monotonic() - self.started) * self.speedup

    # --------------------------------------------------------------- motion
    def _advance(self, drive: Drive, now: float) -> None:
        if drive.move is None:
            return
        t0, p0, p1, v, a, duration = drive.move
        if drive.fault_at is not None and now >= drive.fault_at:
            drive.position = trapezoid_position(p0, p1, v, a, drive.fault_at - t0)
            drive.move, drive.fault_at = None, None
            drive.state = cia402.FAULT
            drive.reached = False
            return
        if now - t0 >= duration:
            drive.position = p1
            drive.move = None
            drive.reached = True
        else:
            drive.position = trapezoid_position(p0, p1, v, a, now - t0)

    def _start(self, drive: Drive, regs: list[int], now: float) -> None:
        m = self.map
        axis = drive.axis
        target = m.units(axis, m.from_words(regs[m.address(axis, "target") : m.address(axis, "target") + 2]))
        velocity = m.units(axis, m.from_words(regs[m.address(axis, "velocity") : m.address(axis, "velocity") + 2], False))
        accel = m.units(axis, m.from_words(regs[m.address(axis, "acceleration") : m.address(axis, "acceleration") + 2], False))
        drive.set_points += 1
        for plan in drive.plans:
            if isinstance(plan, OffsetPlan) and plan.set_point == drive.set_points:
                target += plan.offset
        limits = self.profile.axes[axis]  # software position limits, as a drive has them
        drive.limited = not limits.min <= target <= limits.max
        target = min(max(target, limits.min), limits.max)
        velocity = velocity if velocity > 0 else self.profile.axes[axis].rate
        accel = accel if accel > 0 else self.profile.axes[axis].accel
        duration = trapezoid_time(target - drive.position, velocity, accel)
        drive.move = (now, drive.position, target, velocity, accel, duration)
        drive.reached = duration == 0
        if duration == 0:
            drive.position, drive.move = target, None
        drive.fault_at = None
        for plan in drive.plans:
            if isinstance(plan, FaultPlan) and plan.set_point == drive.set_points:
                drive.fault_at = now + duration / 2
                drive.error_code = plan.code
                if duration == 0:
                    drive.state, drive.reached = cia402.FAULT, False

    def _controlword(self, drive: Drive, word: int, regs: list[int], now: float) -> None:
        old = drive.controlword
        drive.controlword = word
        if word & 0x0080 and not old & 0x0080:  # fault reset: rising edge of bit 7
            if drive.state == cia402.FAULT:
                drive.state, drive.error_code, drive.reached = cia402.SWITCH_ON_DISABLED, 0, True
            return
        if drive.state == cia402.FAULT:
            return
        if word & 0x0082 == 0x0000:
            drive.state, drive.move = cia402.SWITCH_ON_DISABLED, None
        elif word & 0x0087 == 0x0002:  # quick stop
            if drive.axis in self.deaf:
                drive.controlword = old  # never arrived as a quick stop: the drive goes on as it was
                return
            drive.move, drive.reached = None, False
            drive.state = cia402.QUICK_STOP_ACTIVE if drive.state == cia402.OPERATION_ENABLED else cia402.SWITCH_ON_DISABLED
        elif word & 0x0087 == 0x0006:
            drive.state, drive.move = cia402.READY_TO_SWITCH_ON, None
        elif word & 0x008F == 0x0007:
            if drive.state in (cia402.READY_TO_SWITCH_ON, cia402.OPERATION_ENABLED):
                drive.state = cia402.SWITCHED_ON
        elif word & 0x008F == 0x000F:
            if drive.state in (cia402.SWITCHED_ON, cia402.QUICK_STOP_ACTIVE, cia402.OPERATION_ENABLED):
                drive.state = cia402.OPERATION_ENABLED
        if drive.state == cia402.OPERATION_ENABLED and drive.mode == cia402.PROFILE_POSITION:
            if word & 0x0010 and not old & 0x0010:
                self._start(drive, regs, now)
                drive.ack = True
            elif not word & 0x0010:
                drive.ack = False

    # --------------------------------------------------------------- the communication watchdog
    def heard_from(self, peer: str) -> None:
        """A request arrived on ``peer``'s connection: it feeds the watchdogs that connection armed."""
        self.peer = peer
        self.heard[peer] = time.monotonic()

    def watch(self) -> None:
        """Quick stop and fault (0x8130) every drive whose arming connection has been silent too long."""
        wall = time.monotonic()
        late = wall - self.looked - 2 * WATCH_EVERY
        self.looked = wall
        if late > STALL:  # this process was not running: requests may wait unread in its sockets
            for peer in self.heard:  # a drive's firmware is never held up, so that time is not the master's
                self.heard[peer] += late
            self.stalled = max(self.stalled, late)
            return
        now = None
        for drive in self.drives.values():
            if drive.watchdog <= 0 or drive.watched is None:
                continue
            if wall - self.heard.get(drive.watched, wall) <= drive.watchdog:
                continue
            now = self.now() if now is None else now
            self._advance(drive, now)
            silent = wall - self.heard.get(drive.watched, wall)
            drive.move, drive.fault_at, drive.reached, drive.ack = None, None, False, False
            drive.state, drive.error_code = cia402.FAULT, LIFE_GUARD
            drive.watchdog, drive.watched = 0.0, None
            if self.log is not None:
                self._log({"event": "watchdog", "axis": drive.axis, "silent_s": round(silent, 4),
                           "simulator_stalled_s": round(self.stalled, 4),
                           "means": "watchdog expired: quick stop, fault 0x8130", "set": []})

    def _arm(self, drive: Drive, value: int) -> None:
        drive.watchdog = value / 1000.0
        drive.watched = self.peer if value else None

    # --------------------------------------------------------------- the log
    WIDE = ("target", "velocity", "acceleration", "actual")  # 32-bit objects

    def _log_write(self, address: int, values: list[int]) -> None:
        m = self.map
        starts = {m.address(a, n): (a, n) for a in AXES for n in m.offsets}
        wrote = []
        offset = 0
        while offset < len(values):
            at = address + offset
            if at not in starts:
                offset += 1
                continue
            axis, name = starts[at]
            if name in self.WIDE and offset + 1 < len(values):  # written whole: the whole value
                counts = m.from_words(values[offset : offset + 2], name == "target")
                wrote.append({"axis": axis, "object": name, "value": counts, "units": m.units(axis, counts)})
                offset += 2
                continue
            entry: dict = {"axis": axis, "object": name, "value": values[offset]}
            if name == "controlword":
                entry["means"] = cia402.command_name(values[offset])
            elif name in self.WIDE:
                entry["word"] = "first"  # half of a 32-bit value: the other half comes in another request
            wrote.append(entry)
            offset += 1
        self._log({"address": address, "count": len(values), "set": wrote})

    def _log(self, record: dict) -> None:
        assert self.log is not None
        self.log.write(json.dumps({"t": round(time.time(), 6), "peer": self.peer, **record}) + "\n")
        self.log.flush()

    def forces(self) -> dict[str, float]:
        """What each drive exerts now (N; N·m for Z), before noise: the piece's, where one is in the rolls."""
        drives = self.drives
        clamped = drives["P"].position >= CLAMPED_KN
        out = {"Z": 0.0, "X1": 0.0, "X2": 0.0, "U": 0.0, "P": max(drives["P"].position, 0.0) * 1000.0}
        if self.piece is not None and clamped:
            for side in ("X1", "X2"):
                out[side] = self.piece.side_roll(drives[side].position)
            if drives["Z"].move is not None:
                out["Z"] = self.piece.drive(max(drives["X1"].position, drives["X2"].position))
        return out

    def _publish_gauge(self, regs: list[int]) -> None:
        """The gauge's block: valid (status bit 10) with the finished radius of the material under it, when all
        of its chord took one feed (within 1 %); else invalid and 0."""
        gauge = self.gauge
        assert gauge is not None
        radius = None
        if self.track is not None and self.piece is not None:
            under = self.track.under(gauge.distance, gauge.chord)
            if under is not None and under[1] - under[0] <= 0.01 * under[1]:
                radius = self.piece.finished_radius((under[0] + under[1]) / 2)
        status = GAUGE_VALID if radius is not None and radius < 2_000_000 else 0
        regs[gauge.base + GAUGE_STATUS] = status
        counts = round(radius * 1000) if status and radius is not None else 0
        regs[gauge.base + GAUGE_RADIUS:gauge.base + GAUGE_RADIUS + 2] = self.map.to_words(counts)

    def _publish(self, regs: list[int]) -> None:
        if self.gauge is not None:
            self._publish_gauge(regs)
        m = self.map
        forces = self.forces() if m.has("torque") else {}
        per = self.profile.link.force_per_permille
        for axis, drive in self.drives.items():
            regs[m.address(axis, "statusword")] = drive.statusword()
            regs[m.address(axis, "mode_display")] = drive.mode & 0xFFFF
            actual = m.address(axis, "actual")
            regs[actual : actual + 2] = m.to_words(m.counts(axis, drive.position))
            regs[m.address(axis, "error_code")] = drive.error_code
            if forces:
                at = m.address(axis, "torque")
                if axis in self.stuck and abs(m.signed16(regs[at])) > 10:
                    continue  # frozen where it was
                permille = forces[axis] / per[axis] + self.random.gauss(0.0, self.noise)
                regs[at] = max(-32768, min(32767, round(permille))) & 0xFFFF

    # --------------------------------------------------------------- Modbus (mbap.Device)
    def read(self, peer: str, address: int, count: int) -> list[int]:
        if address + count > self.size:
            raise mbap.ModbusException(mbap.ILLEGAL_ADDRESS)
        self.heard_from(peer)
        refused = self.access(READ, 0, address, count, self.registers, None)
        if refused is not None:
            raise mbap.ModbusException(refused)
        return self.registers[address:address + count]

    def write(self, peer: str, address: int, values: list[int]) -> None:
        if address + len(values) > self.size:
            raise mbap.ModbusException(mbap.ILLEGAL_ADDRESS)
        self.heard_from(peer)
        self.access(WRITE, 0, address, len(values), self.registers, values)
        self.registers[address:address + len(values)] = values

    def access(self, function_code, start, address, count, regs, set_values):
        # the device's registers start at address 0 (serve() lays them out so)
        if self.strict and set_values is None and not set(range(address, address + count)) <= self.readable:
            return mbap.ILLEGAL_ADDRESS
        self.watch()
        now = self.now()
        for drive in self.drives.values():
            self._advance(drive, now)
        if self.track is not None:
            drives = self.drives
            self.track.follow(drives["Z"].position, {side: drives[side].position for side in ("X1", "X2")},
                              drives["P"].position >= CLAMPED_KN)
        if set_values is not None and function_code in (6, 16):
            if self.log is not None:
                self._log_write(address - start, list(set_values))
            image = list(regs)
            image[address - start : address - start + len(set_values)] = list(set_values)
            m = self.map
            for axis, drive in self.drives.items():
                mode_at = m.address(axis, "mode") - start
                if address - start <= mode_at < address - start + len(set_values):
                    value = image[mode_at]
                    drive.mode = value - 0x10000 if value & 0x8000 else value
                cw_at = m.address(axis, "controlword") - start
                if address - start <= cw_at < address - start + len(set_values):
                    self._controlword(drive, image[cw_at], image, now)
                if m.has("watchdog"):
                    dog_at = m.address(axis, "watchdog") - start
                    if address - start <= dog_at < address - start + len(set_values):
                        self._arm(drive, image[dog_at])
        self._publish(regs)
        return None


async def serve(profile: MachineProfile, host: str, port: int, speedup: float, faults=(), offsets=(), ready=None,
                strict: bool = False, positions=None, log=None, piece: Piece | None = None, noise: float = 2.0,
                seed: int | None = None, stuck=(), deaf=()) -> None:
    """Serve the rack until cancelled; raises OSError when the port cannot be had, and the rack's own error
    when it failed to serve a request (see mbap)."""
    rack = DriveRack(profile, speedup, faults, offsets, strict, positions, log, piece, noise, seed, stuck, deaf)

    async def watchdogs() -> None:  # a silent master sends no request that would run rack.watch
        while True:
            rack.watch()
            await asyncio.sleep(WATCH_EVERY)

    watching = None

    def bound() -> None:
        nonlocal watching
        if ready is not None:
            ready(rack)
        watching = asyncio.ensure_future(watchdogs())

    try:
        await mbap.serve(rack, host, port, bound)
    finally:
        if watching is not None:
            watching.cancel()


def run_forever(profile: MachineProfile, host: str, port: int, speedup: float, faults=(), offsets=(), ready=None,
                strict: bool = False, positions=None, log_path: str | None = None, piece: Piece | None = None,
                noise: float = 2.0, seed: int | None = None, stuck=(), deaf=()) -> None:
    log = open(log_path, "a", encoding="utf-8") if log_path else None
    try:
        asyncio.run(serve(profile, host, port, speedup, faults, offsets, ready, strict, positions, log, piece, noise,
                          seed, stuck, deaf))
    except KeyboardInterrupt:
        pass
    finally:
        if log is not None:
            log.close()


def parse_position(text: str) -> tuple[str, float]:
    axis, _, value = text.partition("=")
    try:
        if axis.upper() not in AXES:
            raise ValueError
        number = float(value)
        if not math.isfinite(number):
            raise ValueError
    except ValueError:
        raise ValueError(f"--position {text!r}: write AXIS=VALUE, e.g. X1=10") from None
    return axis.upper(), number
