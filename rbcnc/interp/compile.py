"""Source -> canon and diagnostics: the one entry point of check, compile and run.

Checking is compiling: ``rbcnc check`` and every executor call
:func:`compile_file`, and only the executors go on to move anything.
"""

from __future__ import annotations

import os
import re
import traceback
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from rbcnc.canon import Op
from rbcnc.lang.diagnostics import Diagnostic
from rbcnc.lang.parser import Program, parse_program
from rbcnc.runtime.collector import held_off

from .interpreter import Interpreter, Options, resume_module
from .setup import SetupState

if TYPE_CHECKING:  # (the curve and profile modules are imported only by programs that need them)
    from rbcnc.machine.profile import MachineProfile

    from .curves import CurveChoice
    from .records import Explanation, Segment
    from .resume import Checked, Kept

MAX_SAFETY = 200  # safety diagnostics per file (the first problem of a line is the one that matters)


@dataclass(slots=True)
class Compiled:
    path: str
    ops: list[Op] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    program: Program | None = None
    setup: SetupState | None = None
    explanations: dict[int, Explanation] = field(default_factory=dict)  # op index -> its explanation
    segments: list[Segment] = field(default_factory=list)
    curve: CurveChoice | None = None  # when a cycle needed one
    kept: Kept | None = None  # with keep=True: what the compile of a changed text resumes from (interp/resume.py)
    resumed_at: int | None = None  # the block this compile resumed from (None: compiled from the start)

    @property
    def errors(self) -> int:
        return sum(1 for d in self.diagnostics if d.is_error)

    @property
    def warnings(self) -> int:
        return sum(1 for d in self.diagnostics if not d.is_error)

    @property
    def internal_error(self) -> bool:
        return any(d.code == "E900" for d in self.diagnostics)


def compile_source(data: bytes | str, path: str = "<string>", options: Options | None = None,
                   keep: bool = False, previous: Compiled | None = None) -> Compiled:
    """Compile a program.  With ``keep`` the result keeps checkpoints, and a later compile of the changed text
    given it as ``previous`` resumes from the last one before the change (the same result, sooner)."""
    result = Compiled(path)
    # The AST and canon hold no reference cycles; holding the cyclic collector off
    # while they are built saves a fifth of the time on large programs.
    with held_off():
        _compile_into(result, data, path, options, keep, previous)
    result.diagnostics.sort(key=lambda d: (d.line, d.column))
    return result


def _compile_into(result: Compiled, data: bytes | str, path: str, options: Options | None, keep: bool,
                  previous: Compiled | None) -> None:
    try:
        program = parse_program(data, path, (options or Options()).max_work,
                                previous.program if previous is not None else None)
        result.program = program
        result.diagnostics.extend(program.diagnostics)
        if not program.truncated:  # a line with a syntax error is a rejected block: the rest still runs
            base_dir = os.path.dirname(os.path.abspath(path)) if path != "<string>" else os.getcwd()
            would_give = _would_give(program)
            options = options or Options()
            kept = previous.kept if previous is not None else None
            resume = None if kept is None else \
                resume_module().start(kept, program, path, options, would_give, options.curves_dir)
            interp = Interpreter(program, options, base_dir, checkpoints=keep)
            interp.rejected.update(would_give)
            interp.run(resume)
            if interp.checkpoints is not None:
                result.kept = resume_module().Kept(
                    path, options, would_give, program.work, program.blocks, interp.ops, interp.diagnostics,
                    interp.explanations, interp.segments, interp.checkpoints, interp.setup, interp.curve,
                    dict(interp.rejected), interp.reads_to)
            result.resumed_at = resume.checkpoint.pc if resume is not None else None
            result.ops = interp.ops
            result.setup = interp.setup
            result.explanations = interp.explanations
            result.segments = interp.segments
            result.curve = interp.curve
            result.diagnostics.extend(interp.diagnostics)
            if not any(d.is_error for d in result.diagnostics):  # with a block rejected, a gap may follow from it
                result.diagnostics.extend(_unasked_straights(interp.segments))
            # always, over every accepted operation: an error elsewhere never hides the safety checks
            # (but with the program's MACHINE rejected there is no machine to check against)
            if _needs_machine(interp) and "MACHINE" not in interp.rejected:
                start = resume.checkpoint.ops if resume is not None else 0
                said, checked = _safety(interp, resume.kept.checked if resume is not None else None, start)
                result.diagnostics.extend(said)
                if result.kept is not None:
                    result.kept.checked = checked
    except Exception as exc:  # a bug: report it as data, never a traceback
        where = traceback.extract_tb(exc.__traceback__)[-1]
        result.diagnostics.append(
            Diagnostic(
                "E900",
                1,
                1,
                f"internal error: {type(exc).__name__}: {exc} ({os.path.basename(where.filename)}:{where.lineno})",
                "this is a bug in rbcnc; please report it with the program",
            )
        )


_SETUP_WORD = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*[\d.]+[ \t]*)?([A-Za-z]{4,})")
_MOTION_WORD = re.compile(r"(?<![A-Za-z])G[ \t]*0*[01](?![ \t]*[0-9.])", re.I)
_FEED_WORD = re.compile(r"(?<![A-Za-z])F[ \t]*[0-9.]", re.I)


def _would_give(program: Program) -> dict[str, int]:
    """What each line with a syntax error would most likely have given (a setup
    statement, a motion mode, a feed): errors that follow from it are follow-ons."""
    from rbcnc.lang.parser import SETUP_KEYWORDS
    from rbcnc.text.suggest import close

    found: dict[str, int] = {}
    for diag in program.diagnostics:
        if not diag.is_error or not 1 <= diag.line <= len(program.lines):
            continue
        text = program.lines[diag.line - 1].split(";", 1)[0]
        leading = _SETUP_WORD.match(text)
        keyword = close(leading.group(1), SETUP_KEYWORDS, count=1, cutoff=0.75) if leading else []
        if keyword:
            found.setdefault(keyword[0], diag.line)
            continue
        if _MOTION_WORD.search(text):
            found.setdefault("motion", diag.line)
        if _FEED_WORD.search(text):
            found.setdefault("feed", diag.line)
    return found


def _needs_machine(interp: Interpreter) -> bool:
    """Limits need the machine profile: load it only for programs that move."""
    return bool(interp.ops) and any(op.axes for op in interp.ops)


UNASKED_STRAIGHT = 1.0  # mm: a gap between two bent zones longer than this is a straight the program bends


def _unasked_straights(segments: list[Segment]) -> list[Diagnostic]:
    """W507 for every stretch between two bent zones that no block forms: the part comes out with a
    straight there (a G72's L that stops short of the next zone), which a drawing rarely has."""
    found = []
    placed = sorted(segments, key=lambda seg: (seg.start, seg.end))
    reach = None  # the furthest end so far, and its segment
    for seg in placed:
        if reach is not None and seg.target_radius > 0 and reach[1].target_radius > 0 \
                and seg.start - reach[0] > UNASKED_STRAIGHT:
            before, gap = reach[1], seg.start - reach[0]
            length = before.end - before.start
            fix = (f"give the {before.kind} at line {before.line} L{length + gap:g} to bend it on, "
                   if before.kind == "G72" else "") + f"or keep the straight with G72 R0 L{gap:g} between them"
            found.append(Diagnostic("W507", seg.line, seg.column,
                                    f"a {gap:.0f} mm straight that no block asks for, between the "
                                    f"R{before.target_radius:g} zone of line {before.line} (to Z{reach[0]:g}) and "
                                    f"this {seg.kind} (from Z{seg.start:g})", fix))
        if reach is None or seg.end > reach[0]:
            reach = (seg.end, seg)
    return found


def _safety(interp: Interpreter, previous: Checked | None, start: int) -> tuple[list[Diagnostic], Checked | None]:
    """The machine's limits and interlocks over the whole canon (machine/safety.py), and the cycle time; from
    operation ``start`` on where ``previous`` (a kept compile's, whose operations before ``start`` these are)
    says where both stood there."""
    from rbcnc.machine.motion import time_from
    from rbcnc.machine.profile import ProfileError
    from rbcnc.machine.safety import check_from

    try:
        profile = interp.setup.machine
    except ProfileError as exc:
        return [Diagnostic("E505", 1, 1, str(exc))], None
    ops, stock = interp.ops, interp.setup.stock_length
    marks = frozenset(c.ops for c in interp.checkpoints) if interp.checkpoints is not None else frozenset()
    if previous is not None and start in previous.positions and start in previous.times and previous.stock == stock \
            and (previous.profile is profile or previous.profile == profile):
        later, positions = check_from(ops, profile, stock, start, previous.positions[start], marks)
        raw = [item for item in previous.found if item[0] < start] + later
        positions = {index: at for index, at in previous.positions.items() if index < start} | positions
        seconds, times = time_from(ops, profile, start, previous.times[start], marks)
        times = {index: at for index, at in previous.times.items() if index < start} | times
    else:
        raw, positions = check_from(ops, profile, stock, 0, None, marks)
        seconds, times = time_from(ops, profile, 0, None, marks)
    found = []
    seen = set()
    unclamped = interp.rejected.get("clamp")  # a G70 or M10 was rejected: "not clamped" follows from it
    said_unclamped = False
    for index, problem in raw:
        op = ops[index]
        key = (op.line, problem.code, problem.message)
        if key in seen:
            continue
        seen.add(key)
        if unclamped is not None and problem.code == "E514" and "not clamped" in problem.message:
            if said_unclamped:
                continue
            said_unclamped = True
            found.append(Diagnostic(problem.code, op.line, op.column,
                                    f"{problem.message}: the clamp (G70 or M10) at line {unclamped} was rejected",
                                    f"fix line {unclamped} first; this follows from it (said here once)"))
            continue
        found.append(Diagnostic(problem.code, op.line, op.column, problem.message, problem.hint))
        if len(found) >= MAX_SAFETY:
            break
    found.extend(_cycle_time(interp, profile, seconds))
    if interp.checkpoints is None:
        return found, None
    return found, resume_module().Checked(profile, stock, raw, positions, times)


def _cycle_time(interp: Interpreter, profile: MachineProfile, seconds: float) -> list[Diagnostic]:
    """W505 when the estimated cycle time passes the profile's max_cycle_time."""
    if seconds <= profile.max_cycle_time:
        return []
    op = next((op for op in interp.ops if op.axes), interp.ops[0])
    return [Diagnostic(
        "W505", op.line, op.column,
        f"the program's estimated cycle time is {_duration(seconds)}, past {profile.name}'s max_cycle_time of "
        f"{_duration(profile.max_cycle_time)}",
        "check the passes and lengths of its cycles (dry-run shows the time of each block), "
        "or raise max_cycle_time in the machine profile",
    )]


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


MAX_PROGRAM_BYTES = 64 << 20  # a part program larger than this is refused (100 000 lines are about 3 MB)


def read_program(path: str) -> bytes:
    """A program file's bytes, never more than a part program holds (files.bounded.TooLarge, an OSError)."""
    from rbcnc.files.bounded import read_bounded

    return read_bounded(path, MAX_PROGRAM_BYTES, "a part program")


def compile_file(path: str, options: Options | None = None) -> Compiled:
    from rbcnc.files.bounded import TooLarge

    try:
        data = read_program(path)
    except OSError as exc:
        result = Compiled(path)
        hint = ("name a part program's file (100 000 lines are about 3 MB; a device such as /dev/zero never ends)"
                if isinstance(exc, TooLarge) else "")
        result.diagnostics.append(Diagnostic("E100", 1, 1, f"cannot read the file: {exc.strerror or exc}", hint))
        return result
    return compile_source(data, path, options)
