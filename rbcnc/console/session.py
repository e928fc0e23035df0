"""One run at a time at the machine, on the simulated machine or the drives.

A run lives in its own thread; the pages read its state and wait for its
changes (``version``).  The simulated machine forms the part first (it is
deterministic) and then plays its timeline back at ``speedup`` × real time,
so the operator sees the blocks, the axes and the M0 holds as the machine
would do them; a stopped simulated run keeps no run record.  On the drives,
progress comes from the link's own polls, Stop goes through the link's one
stop path (:meth:`DriveLink.request_stop`), and an M0 holds with the drives
watched until Continue.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from rbcnc import canon
from rbcnc.canon import AXES, Op
from rbcnc.interp.compile import Compiled
from rbcnc.interp.interpreter import Options

from .folder import source_lines

TICK = 0.05  # seconds between progress updates of a simulated run (20 a second)
ACTIVE = ("starting", "running", "m0", "measure", "stopping")
START_WAIT = 30.0  # s a start on the drives waits for their start checks before it is answered


class RunBusy(RuntimeError):
    """A second Run while one is under way (the message says which)."""


class Refused(RuntimeError):
    """A start refused before anything moved: the message says why; ``status`` is the console's HTTP answer."""

    def __init__(self, message: str, status: int = 409) -> None:
        super().__init__(message)
        self.status = status


def errors_said(count: int) -> str:
    return f"{count} error{'' if count == 1 else 's'}"


@dataclass
class ConsoleRun:
    """What the pages show of a run, and the handles to continue or stop it."""

    number: int
    program: str  # its name in the programs folder
    path: str
    where: str  # "sim" or the link's URL
    total: int
    lines: list[str]
    resumed: bool = False
    state: str = "starting"  # starting, running, m0, stopping, done, stopped, failed
    index: int | None = None
    line: int | None = None
    positions: dict[str, float] = field(default_factory=dict)
    forces: dict[str, float] = field(default_factory=dict)  # what the drives report: N (N·m for Z)
    messages: list[tuple[int, str]] = field(default_factory=list)
    report: str | None = None  # why it stopped or failed
    next_step: str | None = None
    segments: list[dict[str, Any]] = field(default_factory=list)  # the simulated part's, when done
    record: dict[str, Any] | None = None  # the run record, when done
    record_path: str | None = None
    recorded_into: str | None = None  # the curve this part's measurement went into (once)
    journal_path: str | None = None
    started: float = field(default_factory=time.time)
    finished: float | None = None
    version: int = 0
    _changed: threading.Condition = field(default_factory=threading.Condition, repr=False)
    _continue: threading.Event = field(default_factory=threading.Event, repr=False)
    asking: dict[str, Any] | None = None  # a measured pass waiting for the operator's radius: its line and aim
    _answer: list = field(default_factory=list, repr=False)
    _answered: threading.Event = field(default_factory=threading.Event, repr=False)
    _unsure: float | None = field(default=None, repr=False)  # a far-off radius entered once
    _stop: threading.Event = field(default_factory=threading.Event, repr=False)
    link: Any = field(default=None, repr=False)
    thread: threading.Thread | None = field(default=None, repr=False)
    compiled: Any = field(default=None, repr=False)  # what runs: its operations and segments (the live picture)
    ends: list[tuple[int, dict[str, Any]]] = field(default_factory=list, repr=False)  # (its last operation, segment)
    trace: list[dict[str, float]] = field(default_factory=list, repr=False)  # on the drives: their readings
    on_end: Any = field(default=None, repr=False)  # the manager's: the part's results and the notices
    refused_start: bool = False  # on the drives: it ended before anything was sent (the start was refused)
    accepted: bool = False  # its start was answered as accepted (until then it may still be refused)
    faulted: bool = False  # on the drives: it ended on a drive's fault (not a stop that was asked for)

    # ------------------------------------------------------------------ state
    @property
    def active(self) -> bool:
        return self.state in ACTIVE

    def _publish(self, **changes: Any) -> None:
        with self._changed:
            for name, value in changes.items():
                setattr(self, name, value)
            self.version += 1
            self._changed.notify_all()

    def wait_started(self, timeout: float) -> None:
        """Block until the run is past its start (moving, holding or ended), or ``timeout``."""
        deadline = time.monotonic() + timeout
        seen = -1
        while self.state == "starting" and time.monotonic() < deadline:
            seen = self.wait_change(seen if seen >= 0 else self.version, min(0.2, max(0.0, deadline - time.monotonic())))

    def wait_change(self, seen: int, timeout: float) -> int:
        """Block until the version passes ``seen`` (or ``timeout``); the version now."""
        with self._changed:
            if self.version == seen:
                self._changed.wait(timeout)
            return self.version

    def snapshot(self) -> dict[str, Any]:
        """The run as JSON (the live page's events and ``/run/state``)."""
        with self._changed:
            text = self.lines[self.line - 1].strip() if self.line and 0 < self.line <= len(self.lines) else ""
            return {"run": self.number, "program": self.program, "where": self.where, "state": self.state,
                    "index": self.index, "total": self.total, "line": self.line, "source": text[:200],
                    "positions": dict(self.positions), "forces": dict(self.forces), "messages": [list(m) for m in self.messages[-5:]],
                    "report": self.report, "next_step": self.next_step, "version": self.version,
                    "journal": self.journal_path, "record": self.record_path, "asking": self.asking,
                    "elapsed_s": (self.finished or time.time()) - self.started, "ended": self.ended()}

    def ended(self) -> list[dict[str, Any]]:
        """The segments bent so far, each once its last operation is done: its target and formed radius (on the
        simulated machine) or the feed sent (on the drives)."""
        if self.index is None:
            return []
        done = self.state == "done"
        return [segment for last, segment in self.ends if done or last < self.index]

    def at(self, index: int, op: Op, positions: dict[str, float] | None = None,
           forces: dict[str, float] | None = None) -> None:
        changes: dict[str, Any] = {"index": index, "line": op.line}
        if positions is not None:
            changes["positions"] = positions
        if forces:
            changes["forces"] = forces
        if self.state == "starting":
            changes["state"] = "running"
        self._publish(**changes)

    def say(self, text: str) -> None:
        with self._changed:
            self.messages.append((self.line or 0, text))
            del self.messages[:-50]
        self._publish()

    # ------------------------------------------------------------------ the operator
    def press_continue(self) -> bool:
        if self.state != "m0":
            return False
        self._continue.set()
        return True

    def press_stop(self, reason: str = "stopped by the operator at the console") -> bool:
        if not self.active:
            return False
        self._stop.set()
        if self.link is not None:
            self.link.request_stop(reason)
        self._publish(state="stopping")
        return True

    def hold(self, line: int) -> bool:
        """An M0: hold until Continue (True) or Stop (False).  On the drives this waits in a thread
        of the link's own (:meth:`DriveLink._hold`), which keeps polling them meanwhile: the watchdog
        fed, a fault at the hold seen, a Stop taken at once."""
        self._continue.clear()
        self._publish(state="m0", line=line)
        while not self._continue.wait(0.05):
            if self._stop.is_set():
                return False
        if self._stop.is_set():
            return False
        self._publish(state="running")
        return True

    def measure(self, line: int, aim: float) -> float | None:
        """A measured pass (run --measure ask at the console): wait for the operator's radius from the run
        page's form (None: skipped, or Stop).  On the drives the link waits in a thread of its own and keeps
        polling them meanwhile, as at an M0."""
        self._answered.clear()
        self._answer.clear()
        self._publish(state="measure", line=line, asking={"line": line, "aim": round(aim, 1)})
        while not self._answered.wait(0.05):
            if self._stop.is_set():
                self._publish(asking=None)
                return None
        self._publish(state="running", asking=None)
        return self._answer[0] if self._answer else None

    def press_measure(self, radius: float | None) -> str | None:
        """The operator's radius for the pass waiting (None: skip it; the next pass runs from the force).
        None when taken; else why not (no pass waits, or a radius far off the aim entered once)."""
        from rbcnc.forming.control import far_off

        if self.state != "measure":
            return "no pass is waiting for its radius"
        aim = (self.asking or {}).get("aim")
        if radius is not None and aim and far_off(radius, aim) and radius != self._unsure:
            self._unsure = radius
            return (f"R{radius:g} is {100 * (radius / aim - 1):+.1f} % off the pass's aim (R{aim:g}): enter it again "
                    "to take it, or the right value")
        self._unsure = None
        self._answer.append(radius)
        self._answered.set()
        return None

    def end(self, state: str, report: str | None = None, next_step: str | None = None) -> None:
        finished = time.time()
        if self.on_end is not None and state == "done":  # the results are kept before anyone sees "done"
            self.on_end(self, state, report, finished)
        self._publish(state=state, report=report, next_step=next_step, finished=finished)
        if self.on_end is not None and state != "done":
            self.on_end(self, state, report, finished)


@dataclass(frozen=True)
class PartResult:
    """A part that ended: what the OPC UA server's Results show (a value a segment, on the program's face)."""

    program: str
    when: float  # seconds since the epoch
    ok: bool
    target_radii: tuple[float, ...]
    formed_radii: tuple[float, ...]  # NaN: a segment that did not bend (it sprang back straight)


@dataclass(frozen=True)
class Notice:
    """What the machine's watchers are told: a fault, a stop, a refused start (the console's words)."""

    kind: str  # "fault", "stopped", "refused", "ended"
    message: str
    program: str | None = None


class RunManager:
    """The machine's one run, for every face of it (the console's pages, the OPC UA server): refuses a
    second, keeps the last for its result page, counts the parts and tells its listeners what happened."""

    def __init__(self, options: Options, physics: str = "plant", speedup: float = 1.0) -> None:
        self.options = options
        self.physics = physics
        self.speedup = speedup
        self.current: ConsoleRun | None = None
        self.previous: ConsoleRun | None = None
        self._lock = threading.Lock()
        self._count = 0
        self.parts_done = 0  # parts ended since the manager was made
        self.last_part: PartResult | None = None
        self.listeners: list[Any] = []  # called with a Notice, from whichever thread it happened in

    def notify(self, notice: Notice) -> None:
        for listener in list(self.listeners):
            try:
                listener(notice)
            except Exception:  # noqa: BLE001 - a watcher's failure never stops a run or a start
                continue

    def start_checked(self, name: str, path: str, checked: Any, link: str | None, on_link: bool,
                      reset_faults: bool = False, ask: bool = False) -> ConsoleRun:
        """Start ``name`` (checked by the folder: ``checked.errors``, ``checked.compiled``) on the simulated
        machine or the drives, with every check a console run makes; Refused (and a notice) when it does not
        start, with nothing changed."""
        from rbcnc.jobs import linked

        try:
            if checked.errors:
                raise Refused(f"{name} does not pass the checker ({errors_said(checked.errors)}): it does not run",
                              422)
            if not on_link:
                run = self.start_sim(name, checked.compiled)
                run.accepted = True
                return run
            if link is None:
                raise Refused("this console has no drive link (start it with --link URL)", 400)
            previous = self.current
            run = self.start_link(name, path, link, None, reset_faults, ask)
            run.wait_started(START_WAIT)  # the drives' own start checks (positions, faults) answer first
            if not (run.state == "failed" and run.refused_start):
                run.accepted = True
                return run
            with self._lock:  # refused by the drives before anything was sent: the machine is as it was
                if self.current is run:
                    self.current = previous
            raise Refused(run.report or "the drives refused the start", 422)
        except RunBusy as exc:
            refused = Refused(str(exc), 409)
        except linked.SetupError as exc:
            refused = Refused(str(exc), 422)
        except Refused as exc:
            refused = exc
        self.notify(Notice("refused", f"start of {name} refused: {refused}", name))
        raise refused

    def _ended(self, run: ConsoleRun, state: str, report: str | None, finished: float) -> None:
        if run.refused_start:  # a refused start (start_checked says so): not a fault of the machine
            return
        if state == "done":
            try:
                self.last_part = part_result(run, self.physics, finished)
            except Exception as exc:  # noqa: BLE001 - the part is done: its results are said missing, not the run
                self.last_part = PartResult(run.program, finished, False, (), ())
                run.say(f"the part's results could not be worked out: {type(exc).__name__}: {exc}")
            self.parts_done += 1
            self.notify(Notice("ended", f"{run.program}: part done", run.program))
        elif state in ("stopped", "failed"):
            self.notify(Notice("stopped" if state == "stopped" and not run.faulted else "fault",
                               f"{run.program}: {report or state}", run.program))

    def _claim(self, program: str, path: str, where: str, total: int, resumed: bool = False) -> ConsoleRun:
        with self._lock:
            current = self.current
            if current is not None and current.active:
                where_now = "the simulated machine" if current.where == "sim" else current.where
                at = f", line {current.line}" if current.line else ""
                raise RunBusy(f"{current.program} is running on {where_now} ({current.state}{at}): "
                              "stop it or let it finish first")
            self._count += 1
            self.previous = current  # what the machine showed before this start (kept while it may be refused)
            self.current = ConsoleRun(self._count, program, path, where, total, source_lines(path), resumed,
                                      on_end=self._ended)
            return self.current

    def _start(self, run: ConsoleRun, target, *args: Any) -> ConsoleRun:
        run.thread = threading.Thread(target=_guarded, args=(run, target, *args), name=f"rbcnc-run-{run.number}",
                                      daemon=False)
        run.thread.start()
        return run

    def start_sim(self, program: str, compiled: Compiled) -> ConsoleRun:
        run = self._claim(program, compiled.path, "sim", len(compiled.ops))
        return self._start(run, self._play, compiled)

    def start_link(self, program: str, path: str, url: str, resume: str | None = None,
                   reset_faults: bool = False, ask: bool = False) -> ConsoleRun:
        from rbcnc.jobs import linked

        previous = self.current
        run = self._claim(program, path, url, 0, resumed=resume is not None)
        try:
            prepared = linked.prepare(path, url, self.options, None, resume, None, reset_faults)
        except linked.SetupError:
            with self._lock:  # refused before anything was sent: the machine's state is as it was
                if self.current is run:
                    self.current = previous
            raise
        run.total = len(prepared.compiled.ops)
        run.journal_path = prepared.journal_path
        return self._start(run, self._drive, prepared, url, ask)

    def shutdown(self, reason: str) -> None:
        """Stop whatever runs (the drives through the link's stop path) and wait for it."""
        run = self.current
        if run is None:
            return
        run.press_stop(reason)
        if run.thread is not None:
            run.thread.join(30)

    # ------------------------------------------------------------------ the simulated machine
    def _play(self, run: ConsoleRun, compiled: Compiled) -> None:
        from rbcnc.jobs import run_records, runs
        from rbcnc.machine.safety import Monitor

        run.compiled = compiled
        outcome = runs.execute(compiled, physics=self.physics)
        sim = outcome.sim
        run.ends = _segment_ends(compiled, [s.to_json() for s in outcome.segments])
        if sim is None or compiled.setup is None:
            run.end("failed", "the program did not pass the checker: nothing ran")
            return
        # now: the program as it was checked, with the feeds the force loop sent and the radii it measured
        record = run_records.build(compiled, "sim", self.physics, applied=sim.applied, measured=sim.measured)
        monitor = Monitor(compiled.setup.machine)
        run._publish(state="running", positions=dict(monitor.position))
        ended = sim.completed if sim.problem is not None else len(compiled.ops)
        for index, op in enumerate(compiled.ops[:ended]):
            start = dict(monitor.position)
            run.at(index, op, start)
            if op.kind == canon.STOP and not op.optional:
                if not run.hold(op.line):
                    run.end("stopped", f"stopped by the operator at the M0 on line {op.line}")
                    return
            elif op.kind == canon.STOP:
                run.say(f"optional stop (M1) at line {op.line}: passed")
            elif op.kind == canon.MESSAGE:  # (MSG, …), and DEBUG and PRINT with their values
                run.say(f"{'message' if op.origin is None else op.origin} (line {op.line}): {op.message}")
            seconds = sim.durations[index] if index < len(sim.durations) else 0.0
            if not self._move(run, op, start, seconds):
                run.end("stopped", f"stopped by the operator at operation {index} (line {op.line}); "
                                   "the simulated part is not finished")
                return
            monitor.apply(op)
        if sim.problem is not None:
            failed = sim.failed_op
            run.end("failed", f"the simulated machine stopped at line {failed.line if failed else '?'}: "
                              f"{sim.problem.code} {sim.problem.message}")
            return
        run._publish(positions=dict(monitor.position))
        try:
            path = run_records.append(compiled.path, record)
        except OSError as exc:
            run.end("done", f"the part is done, but its run record could not be written: {exc.strerror or exc}")
            return
        run.segments = [s.to_json() for s in outcome.segments]
        run.record, run.record_path = record, path
        run.end("done")

    def _move(self, run: ConsoleRun, op: Op, start: dict[str, float], seconds: float) -> bool:
        """Play one operation's motion back; False when Stop was pressed."""
        targets = dict(op.axes)
        if not targets or seconds <= 0:
            return not run._stop.is_set()
        began = time.monotonic()
        while True:
            if run._stop.is_set():
                return False
            share = min(1.0, (time.monotonic() - began) * self.speedup / seconds)
            run.at(run.index or 0, op, {axis: start[axis] + share * (targets.get(axis, start[axis]) - start[axis])
                                        for axis in AXES})
            if share >= 1.0:
                return True
            time.sleep(min(TICK, max(0.0, (1.0 - share) * seconds / self.speedup)))

    # ------------------------------------------------------------------ the drives
    def _drive(self, run: ConsoleRun, prepared, url: str, ask: bool = False) -> None:
        from rbcnc.jobs import linked, run_records
        from rbcnc.machine.link.client import DriveLink, LinkError, parse_url

        compiled = prepared.compiled
        machine = compiled.setup.machine
        link = DriveLink(machine, parse_url(url), interactive=True, say=run.say, handle_signals=False,
                         controller=compiled.curve.controller() if compiled.curve is not None else None,
                         # a measured pass: the gauge where the machine has one; else the operator, when the Run
                         # form asked for it (the radius in the run page's form); else as planned
                         measure="gauge" if machine.gauge is not None else ("ask" if ask else "off"),
                         ask=run.measure)
        link.confirm = lambda: run.hold(link.op.line if link.op else 0)  # the link polls the drives meanwhile
        last = [0.0]
        latest: list[Any] = [None]  # the drives' last reading: what the done (or stopped) page shows

        run.compiled = compiled
        run.ends = _segment_ends(compiled, [{"line": s.line, "kind": s.kind, "target_radius": s.target_radius,
                                             "radius": None, "feed_mm": s.feed, "error_pct": None}
                                            for s in compiled.segments])

        def observe(status) -> None:  # the link's polls, at most 20 updates a second
            latest[0] = status
            reading = {axis: status[axis].actual for axis in AXES}
            trace = run.trace
            if not trace or any(abs(reading[axis] - trace[-1][axis]) > TRACE_STEP for axis in AXES):
                if len(trace) < TRACE_MOST:  # what the picture of the part is bent from: the drives' own moves
                    trace.append(reading)
            now = time.monotonic()
            if now - last[0] >= TICK and link.op is not None:
                last[0] = now
                run.at(link.index or 0, link.op, {axis: status[axis].actual for axis in AXES},
                       {axis: status[axis].force for axis in AXES if status[axis].force is not None})

        link.observer = observe
        run.link = link
        record = run_records.build(compiled, url, None, prepared.journal_path)  # the program as it was checked
        if run._stop.is_set():
            link.request_stop("stopped by the operator at the console")
        def truth() -> None:  # the axes and forces as the drives last reported them, never the plan's
            status = latest[0]
            if status is not None:
                run._publish(positions={axis: status[axis].actual for axis in AXES},
                             forces={axis: status[axis].force for axis in AXES if status[axis].force is not None})

        try:
            link.run(compiled.ops, prepared.plan, lambda index, op: run.at(index, op))
        except LinkError as exc:
            truth()
            advice = linked.stop_advice(exc, run.program, url, prepared.journal_path if link.journal else None)
            report = linked.stop_report(exc, run.lines, prepared.journal_path if link.journal else None, None)
            run.refused_start = not (exc.sent or link.wrote)  # the drives refused it: nothing was sent
            run.faulted = " faulted: " in str(exc) or "fault" in set(getattr(exc, "stop_states", {}).values())
            run.end("stopped" if exc.sent or link.wrote else "failed", report.text,
                    "Resume finishes the part from its journal" if advice and "--resume" in advice else advice)
            return
        truth()
        try:
            record = run_records.with_loop(record, compiled, link.applied)
            run.record_path = run_records.append(compiled.path, record)
            run.record = record
        except OSError as exc:
            run.end("done", f"the part is done, but its run record could not be written: {exc.strerror or exc}")
            return
        run.end("done")


def _segment_ends(compiled: Any, segments: list[dict[str, Any]]) -> list[tuple[int, dict[str, Any]]]:
    """Each segment with the index of the last operation of its block: it has ended when the run is past it."""
    last: dict[int, int] = {}
    for index, op in enumerate(compiled.ops):
        last[op.line] = index
    return [(last.get(int(segment.get("line") or 0), len(compiled.ops)), segment) for segment in segments]


TRACE_STEP = 0.05  # mm (kN for P) an axis moves before the next reading is kept for the picture
TRACE_MOST = 50_000  # readings kept of one run (a few per mm of a long part)


def so_far(run: ConsoleRun, physics: str) -> Any:
    """The part as bent so far (jobs.runs.formed_so_far): on the simulated machine, the program's operations
    done and the one under way cut where the axes stand; on the drives, the moves their readings make."""
    from rbcnc.jobs import runs

    compiled = run.compiled
    if compiled is None:
        return None
    if run.where != "sim":
        return runs.formed_so_far(compiled, runs.moves_read(list(run.trace)), physics)
    index = run.index if run.index is not None else -1
    ops = list(compiled.ops[:max(index, 0)])
    if 0 <= index < len(compiled.ops) and run.state not in ("done",):
        op = compiled.ops[index]
        here = dict(run.positions)
        ops.append(op._replace(axes=tuple((axis, here.get(axis, value)) for axis, value in op.axes)))
    elif run.state == "done":
        ops = list(compiled.ops)
    return runs.formed_so_far(compiled, ops, physics)


def part_result(run: ConsoleRun, physics: str, when: float) -> PartResult:
    """The results of a part that ended: on the simulated machine, its segments as simulated; on the drives,
    the part the moves they were sent and reached bend (each within its window; the side-roll feeds the force
    loop and the gauge along a pass sent instead of the plan's), by the simulator's physics, each segment judged
    against its target as verify judges it.  (Not the drives' readings as the run page's picture draws them:
    those are polls, and a loaded machine polls too seldom to see every move.)"""
    segments = run.segments
    if run.where != "sim" and run.compiled is not None and run.compiled.setup is not None:
        from rbcnc import canon
        from rbcnc.jobs import runs

        compiled = run.compiled
        sent = getattr(run.link, "sent_feeds", {}) or {}
        ops = [op._replace(axes=canon.ordered({**dict(op.axes), **sent[index]})) if index in sent else op
               for index, op in enumerate(compiled.ops)]
        part = runs.formed_so_far(compiled, ops, physics)
        if part is not None:
            setup = compiled.setup
            segments = [runs.judge(segment, part, setup.tolerance, setup.machine.straight_sagitta,
                                   setup.section).to_json() for segment in compiled.segments]
    targets, formed = [], []
    for segment in segments:
        on_face = segment.get("face") not in (None, "centre") and segment.get("face_target_radius") is not None
        target = segment.get("face_target_radius") if on_face else segment.get("target_radius")
        radius = segment.get("face_radius") if on_face else segment.get("radius")
        targets.append(float(target) if target is not None else float("nan"))
        formed.append(float(radius) if radius is not None else float("nan"))
    ok = bool(segments) and all(bool(segment.get("ok")) for segment in segments)
    return PartResult(run.program, when, ok, tuple(targets), tuple(formed))


def _guarded(run: ConsoleRun, target, *args: Any) -> None:
    """A run's thread: whatever happens, the run ends with a state the pages can show."""
    try:
        target(run, *args)
    except BaseException as exc:  # noqa: BLE001 - a bug must not leave the run "running"
        if run.active:
            run.end("failed", f"internal error: {type(exc).__name__}: {exc} (this is a bug; please report it)")
        if not isinstance(exc, Exception):
            raise
