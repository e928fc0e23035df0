"""What `rbcnc run --link`, `--resume`, `--from-block` and `rbcnc home` do:
compile and check, work out where the run starts and the state the drives must
be found in, and hand both to the drive link.

A fresh run starts from the state the checker assumed (side rolls at 0, lower
roll open, no clamp force; Z, the upper roll, as found).  A resume starts at
the first operation its journal does not mark done, from the positions the
last done operation left (or on the way of the interrupted one); the journal
must be this program's (SHA-256 of its content) and the program must still
compile to the same canon.  ``--from-block N`` starts at operation N (the
journal's numbering) from the program's state there.
"""

from __future__ import annotations

import os
import shlex
from dataclasses import dataclass
from typing import Any

from rbcnc.canon import AXES
from rbcnc.interp.compile import Compiled, compile_file, compile_source
from rbcnc.interp.interpreter import Options
from rbcnc.machine.link import journal as journals
from rbcnc.machine.link.bus import LinkError
from rbcnc.machine.link.client import StartPlan
from rbcnc.machine.safety import Monitor


class SetupError(ValueError):
    """A linked run that cannot start (nothing was connected or sent); ``str`` says why and what to do."""

    def __init__(self, message: str, compiled: Compiled | None = None) -> None:
        super().__init__(message)
        self.compiled = compiled


@dataclass(slots=True)
class Prepared:
    compiled: Compiled
    plan: StartPlan
    journal_path: str | None


def default_journal(program: str) -> str:
    return os.path.splitext(os.path.abspath(program))[0] + ".journal.jsonl"


def _corrected_axes(compiled: Compiled, first: int) -> dict[str, tuple[float, float]]:
    """The axes whose last move before operation ``first`` was a feed the force loop adjusts: axis -> the band
    (low, high) it may have put the side roll anywhere in (and which the check accepted)."""
    found: dict[str, tuple[float, float]] = {}
    for op in compiled.ops[:first]:
        for axis, _ in op.axes:
            found.pop(axis, None)
        if op.adjust is not None:
            found[op.adjust.axis] = (op.adjust.low, op.adjust.high)
    return found


def _state_before(compiled: Compiled, first: int, adjusted: dict | None = None, inline: dict | None = None) -> dict:
    """Every axis' position once operations 0 … first-1 are done (``adjusted``: index -> (axis, feed),
    the corrections a journal says the force loop made; ``inline``: those the gauge along a continuous pass made,
    each within the correction band of its piece's plan: a resumed part keeps them)."""
    if compiled.setup is None:
        raise SetupError("the program did not compile: nothing was sent to the drives")
    machine = compiled.setup.machine
    monitor = Monitor(machine)
    for index, op in enumerate(compiled.ops[:first]):
        planned = dict(monitor.position)
        monitor.apply(op)
        if adjusted and index in adjusted and op.adjust is not None and adjusted[index][0] == op.adjust.axis:
            axis, feed = adjusted[index]
            monitor.position[axis] = min(max(feed, op.adjust.low), op.adjust.high)
        if inline and index in inline and op.aim is not None:
            axis, feed = inline[index]
            held = op.target(axis)
            plan = planned[axis] if held is None else held
            band = machine.correction_band * plan
            monitor.position[axis] = min(max(feed, plan - band), plan + band)
    return dict(monitor.position)


def _along_the_pass(compiled: Compiled, first: int, state: dict) -> dict[str, tuple[float, float]]:
    """Where the axes may stand when a run stopped in a continuous pass: Z had one set-point for the run of the
    pass and ran on while its pieces were journalled (and through its quick stop), so it stands anywhere along the
    rest of the pass, and the side rolls anywhere between the pieces' feeds (and, where the gauge along the pass
    corrects, within the band of their plan): the link takes up the pass at the piece Z stands in."""
    ops = compiled.ops
    machine = compiled.setup.machine if compiled.setup is not None else None
    assert machine is not None
    last = first
    while last + 1 < len(ops) and ops[last].blend:
        last += 1
    band = machine.correction_band if machine.gauge is not None else 0.0
    found = {}
    for axis in ("Z", "X1", "X2"):
        values: list[float] = [state[axis]]
        for op in ops[first:last + 1]:
            target = op.target(axis)
            if target is not None:
                values.append(target)
        low, high = min(values), max(values)
        found[axis] = (low, high) if axis == "Z" else (low * (1 - band), high * (1 + band))
    return found


def command(program: str, url: str, *extra: str) -> str:
    return shlex.join(["rbcnc", "run", program, "--link", url, *extra])


def prepare(program: str, url: str, options: Options | None = None, journal_path: str | None = None,
            resume: str | None = None, from_block: int | None = None, reset_faults: bool = False) -> Prepared:
    """Compile, check and plan the start; SetupError when it cannot start."""
    compiled = compile_file(program, options)
    if compiled.errors:
        raise SetupError(f"{program} does not pass the checker: nothing was sent to the drives", compiled)
    if not compiled.ops or compiled.setup is None:
        raise SetupError(f"{program} has no operations: nothing to send")
    try:
        program_hash = journals.sha256_file(program)
    except OSError as exc:
        raise SetupError(f"cannot read {program}: {exc.strerror or exc}") from None
    canon_hash = journals.canon_digest(compiled.ops)
    header: dict[str, Any] = {"program": os.path.abspath(program), "sha256": program_hash, "canon_sha256": canon_hash}
    ops = compiled.ops
    if resume is not None:
        try:
            journals.check_free(resume)
        except journals.JournalError as exc:
            raise SetupError(f"{exc}; nothing was sent to the drives") from None
        plan = _resume_plan(compiled, program, url, resume, program_hash, canon_hash, header)
        plan.reset_faults = reset_faults
        return Prepared(compiled, plan, resume)
    journal_path = journal_path or default_journal(program)
    try:
        journals.prepare(journal_path)
    except journals.JournalError as exc:
        raise SetupError(f"{exc}; nothing was sent to the drives") from None
    folder = os.path.dirname(os.path.abspath(journal_path))
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
        raise SetupError(f"cannot write the journal {journal_path}: its folder does not exist or is not writable; "
                         "nothing was sent to the drives")
    try:
        journals.check_free(journal_path)  # (after the folder's check: the lock makes no folder of its own)
    except journals.JournalError as exc:
        raise SetupError(f"{exc}; nothing was sent to the drives") from None
    header = {"rbcnc_journal": journals.FORMAT, **header}
    if from_block is not None:
        if not 0 <= from_block < len(ops):
            raise SetupError(f"--from-block {from_block}: the program has operations 0 … {len(ops) - 1} "
                             "(rbcnc dry-run lists them)")
        state = _state_before(compiled, from_block)
        corrected = _corrected_axes(compiled, from_block)  # a side roll the force loop may have moved in its band
        plan = StartPlan(first=from_block, expected={a: v for a, v in state.items() if a not in corrected},
                         on_the_way=corrected, reset_faults=reset_faults, journal_path=journal_path,
                         header={**header, "from_block": from_block},
                         what=f"operation {from_block} (line {ops[from_block].line})",
                         next_step=f"bring the axes to the state at operation {from_block}, or start where the "
                                   "machine stands")
        return Prepared(compiled, plan, journal_path)
    state = _state_before(compiled, 0)
    expected = {axis: state[axis] for axis in AXES if axis != "Z"}
    plan = StartPlan(first=0, expected=expected, reset_faults=reset_faults, journal_path=journal_path, header=header,
                     what="the program",
                     next_step=f"bring the machine to its start state with: rbcnc home --link {shlex.quote(url)}"
                               " (or finish a stopped part with --resume JOURNAL)")
    return Prepared(compiled, plan, journal_path)


def _resume_plan(compiled: Compiled, program: str, url: str, path: str, program_hash: str, canon_hash: str,
                 header: dict) -> StartPlan:
    try:
        record = journals.read(path)
    except journals.JournalError as exc:
        raise SetupError(f"{exc}; nothing was sent to the drives") from None
    start = record.start
    if start.get("sha256") != program_hash:
        raise SetupError(f"{path} is the journal of another program (or {program} has changed since it was "
                         f"written): resuming would finish another part; nothing was sent")
    if start.get("canon_sha256") != canon_hash:
        raise SetupError(f"{program} now compiles to other moves than when {path} was started (a curve, profile "
                         "or option changed?); resume with what it compiled to then, or start a new part; nothing was sent")
    ops = compiled.ops
    first = record.next_index()
    if record.finished() or first >= len(ops):
        raise SetupError(f"{path} says the part was finished: nothing to resume")
    state = _state_before(compiled, first, record.adjusted(), record.inline_feeds())
    on_the_way = {}
    if record.sent_without_done(first) is not None:
        on_the_way = {axis: (state[axis], target) for axis, target in ops[first].axes}
        adjust = ops[first].adjust
        if adjust is not None and adjust.axis in on_the_way:
            # the force loop may have sent its correction before the run died (an adjust line, or an adjusted one
            # without its done): the side roll stands between where the operation started and anywhere in the
            # band the check accepted; the operation runs again from there, and the loop reads the piece anew
            start, target = on_the_way[adjust.axis]
            on_the_way[adjust.axis] = (min(start, target, adjust.low), max(start, target, adjust.high))
    if compiled.setup is not None and ops[first].kind == "feed" and (ops[first].blend or (first and ops[first - 1].blend)):
        on_the_way.update(_along_the_pass(compiled, first, state))
    expected = {axis: value for axis, value in state.items() if axis not in on_the_way}
    measured = {e["index"]: e for e in record.events if e.get("event") == "measured"
                and isinstance(e.get("index"), int) and not isinstance(e.get("index"), bool) and e["index"] < first}
    adjusted = {index: feed for index, (_, feed) in record.adjusted().items() if index < first}
    return StartPlan(first=first, expected=expected, on_the_way=on_the_way, journal_path=path, append=True,
                     measured=measured, adjusted=adjusted,
                     header={**header, "cut_line": record.cut_line} if record.cut_line else header,
                     what=f"operation {first} (line {ops[first].line}, where the journal stops)",
                     next_step=f"the machine was moved since the stop; bring the axes back, or start from a block "
                               f"you choose with: {command(program, url, '--from-block', 'N')}")


def prepare_home(machine: str, options: Options | None = None) -> Compiled:
    """G28 as a program (side rolls to 0, then the lower roll open and no clamp force; Z stays)."""
    text = f'MACHINE "{machine}"\nG28\nM30\n'
    compiled = compile_source(text.encode(), os.path.join(os.getcwd(), "<home>"), options)
    if compiled.errors:
        raise SetupError("; ".join(d.message for d in compiled.diagnostics if d.is_error))
    return compiled


def stop_advice(error, program: str | None, url: str, journal_path: str | None) -> str | None:
    """The operator's next step after a stop."""
    if getattr(error, "next_step", None):
        return error.next_step
    if program is None or journal_path is None or not error.sent and error.index is None:
        return None
    # a drive faulted, or one whose watchdog the stop left armed (its quick stop not confirmed, or not reached):
    # that watchdog fires once the link is gone, and the drive waits in fault (0x8130) for a reset
    left_armed = set(getattr(error, "quick_stopped", None) or ()) != {"Z", "X1", "X2", "U", "P"}
    faulted = "fault" in str(error) or left_armed
    return "finish the part with: " + command(program, url, "--resume", journal_path, *(["--reset-faults"] if faulted else []))


@dataclass(frozen=True, slots=True)
class StopReport:
    """What a stopped link run tells the operator: text, JSON and the exit code."""

    text: str
    data: dict[str, Any]
    exit_code: int


def stop_report(exc: LinkError, lines: list[str], journal_path: str | None, advice: str | None,
                verbose: bool = False) -> StopReport:
    """The report of a run the link stopped (after the machine is stopped): where, what
    reached the drives, the journal and the next step.  Exit 128 + the signal's number when
    a signal ended it (130 SIGINT, 131 SIGQUIT, 143 SIGTERM, …), 3 a bug, 1 otherwise."""
    op = exc.op
    where = ""
    if op is not None:
        block = f"N{op.seq}, " if op.seq is not None else ""
        source = lines[op.line - 1].strip() if 0 < op.line <= len(lines) else ""
        where = f" at operation {exc.index} ({block}line {op.line}: {source[:60]})"
    axis = f", axis {exc.axis}" if exc.axis and f"drive {exc.axis}" not in str(exc) else ""
    unconfirmed = [a for a in getattr(exc, "unconfirmed", []) if a not in exc.quick_stopped]
    not_taken = [a for a in getattr(exc, "not_taken", []) if a in unconfirmed]
    unanswered = [a for a in unconfirmed if a not in not_taken]
    if not exc.sent and not exc.quick_stopped and not unconfirmed:
        stopped = "no set-point was sent"
    elif exc.quick_stopped or unconfirmed:
        states = getattr(exc, "stop_states", None) or {}
        took = [a for a in exc.quick_stopped if states.get(a, "quick stop active") == "quick stop active"]
        parts = [f"quick stop confirmed by {' '.join(took)}"] if took else []
        for state in ("fault", "disabled"):
            named = [a for a in exc.quick_stopped if states.get(a) == state]
            if named:
                parts.append(f"stopped, in {state}: {' '.join(named)}" if state == "fault" else
                             f"stopped, {state}: {' '.join(named)}")
        if not_taken:
            parts.append(f"NOT confirmed: {' '.join(not_taken)} (the quick stop was answered but the drive still "
                         "reports operation enabled; rbcnc fell silent so that its watchdog stops it: check that it "
                         "stopped, or use the emergency stop)")
        if unanswered:
            parts.append(f"sent, not confirmed: {' '.join(unanswered)} (no answer: it may have landed; the drives' "
                         "watchdog stops what it did not reach)")
        stopped = "; ".join(parts)
        missing = [a for a in ("Z", "X1", "X2", "U", "P") if a not in exc.quick_stopped and a not in unconfirmed]
        if missing:
            stopped += f"; NOT reached: {' '.join(missing)} (use the machine's emergency stop)"
    else:
        stopped = "no quick stop could be sent: the drives cannot be reached (use the machine's emergency stop)"
    code = 3 if exc.bug else 128 + exc.signal if exc.signal else 1
    data = {"ok": False, "error": str(exc), "axis": exc.axis, "index": exc.index, "line": op.line if op else None,
            "quick_stopped": exc.quick_stopped, "unconfirmed": unconfirmed, "not_taken": not_taken,
            "states": getattr(exc, "stop_states", None) or {}, "journal": journal_path, "next": advice, "signal": exc.signal}
    text = f"drive link stopped{where}{axis}: {exc}\n  {stopped}" if exc.sent or exc.quick_stopped or where else \
        f"drive link: {exc}" + ("" if "nothing was sent" in str(exc) else "\n  nothing was sent to the drives")
    if journal_path:
        text += f"\n  journal: {journal_path}"
    if advice:
        text += f"\n  next: {advice}"
    if verbose and exc.detail:
        text += f"\n  driver: {exc.detail}"
    return StopReport(text, data, code)
