"""Re-checking a changed program from where it changed (the language server's re-check as you type).

A one-line change in a program of 2 000 radii re-ran all 2 000 cycle blocks.  The interpreter
can keep *checkpoints*: every so many blocks, a copy of its state (parameters, modal state,
setup, positions, the open span, the curve chosen, what it has said) and how long its lists of
operations, diagnostics and segments were.  A later compile of the changed text starts from the
last checkpoint before the first changed line, taking the earlier operations, diagnostics and
segments as they were; then it runs on as a full compile would.

A checkpoint is used only where that gives the same result as compiling from the start:

- the program has no O-words but its number (so blocks run once each, in order), nor had the earlier one;
- the same path and options, and the same lines that did not parse (what they would have given);
- every block before the checkpoint, and every later block one of them looked at (a G72's
  lookahead to the next G71 E2), is unchanged: the same line number and the same text;
- the files the state came from are as they were: the machine profile named by path, the curve
  file, the curve store's folder (a curve recorded or added changes it) and ``RBCNC_CURVES``.
  A store in PostgreSQL is never taken on trust: such a program is compiled from the start.

Anything else compiles from the start.  tests/test_resume.py compares resumed compiles with full
ones over random edits.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rbcnc.lang.ast import Block
    from rbcnc.lang.diagnostics import Diagnostic
    from rbcnc.lang.parser import Program

    from .curves import CurveChoice
    from .draft import Modal, Span
    from .records import Explanation, Segment
    from .setup import SetupState

MOST = 64  # checkpoints a compile keeps: one every max(EVERY, blocks / MOST) blocks
EVERY = 32


@dataclass(slots=True)
class Checkpoint:
    """The interpreter's state before the block at ``pc`` (copies of all it changes as it runs)."""

    pc: int
    reads_to: int  # the furthest block that any block before pc read (itself, or by lookahead)
    ops: int
    diagnostics: int
    segments: int
    work: int
    ops_counted: int
    budget: int
    numbered: list[float]
    globals: dict[str, float]
    frames: list[dict[str, float]]
    modal: Modal
    setup: SetupState
    position: dict[str, float]
    moved: bool
    rejected: dict[str, int]
    open_span: Span | None
    curve: CurveChoice | None
    seen: set[tuple[Any, ...]]
    world: tuple[Any, ...] | None  # the files the state came from (None: not to be trusted later)
    rolling: Any = None  # a continuous pass under way there (draft.Rolling)


@dataclass(slots=True)
class Kept:
    """What a compile keeps so that the next compile of the changed text can resume it."""

    path: str
    options: object  # the compile's Options (compared, never read)
    would_give: dict[str, int]
    work: int  # what parsing the program spent
    blocks: list[Block]
    ops: list[Any]
    diagnostics: list[Diagnostic]  # the interpreter's own (not the parser's, not the safety checks')
    explanations: dict[int, Explanation]
    segments: list[Segment]
    checkpoints: list[Checkpoint] = field(default_factory=list)
    setup: SetupState | None = None  # the state the run ended in, for a compile that rejoins it
    curve: CurveChoice | None = None
    rejected: dict[str, int] = field(default_factory=dict)
    reads_to: int = -1
    checked: Checked | None = None  # the safety checks and the cycle time over its operations


@dataclass(slots=True)
class Checked:
    """A kept compile's safety checks and cycle-time estimate, and where both stood before the operations of
    each checkpoint: a resumed compile checks its operations from the checkpoint it resumed at."""

    profile: Any  # the MachineProfile checked against
    stock: float | None
    found: list[tuple[int, Any]]  # (operation index, Problem), in order
    positions: dict[int, dict[str, float]]  # operation index -> the monitor's position before it
    times: dict[int, tuple[float, dict[str, float]]]  # operation index -> (time so far, position) before it


@dataclass(slots=True)
class Resume:
    """Where a compile of a changed program starts (``checkpoint``), and after which block (``after``) its
    state may meet the earlier compile's again, so that the rest of that compile is taken as it was (None:
    the blocks after the change moved, and it runs to the end)."""

    checkpoint: Checkpoint
    kept: Kept
    after: int | None
    by_pc: dict[int, Checkpoint] = field(default_factory=dict)


def straight(program: Program) -> bool:
    """No O-word but a program number (``O2001``): every block runs once, in order (checkpoints are kept
    only then)."""
    from rbcnc.lang.ast import OWord

    for block in program.blocks:
        body = block.template.body
        if isinstance(body, OWord):  # a construct, or a subprogram (O100 … M99) after the main program's end
            return False
    return True


def spacing(program: Program) -> int:
    return max(EVERY, len(program.blocks) // MOST + 1)


def _stat(path: str | None) -> tuple[Any, ...]:
    if not path:
        return (path,)
    try:
        found = os.stat(path)
    except OSError:
        return (path, None)
    return (path, found.st_mtime_ns, found.st_size, found.st_ino)


def world(setup: SetupState, curves_dir: str | None, curve: CurveChoice | None) -> tuple[Any, ...] | None:
    """The files a state of ``setup`` and ``curve`` came from, as they are now; None where they cannot be checked."""
    from rbcnc.store.curves import is_database

    from .curves import store_folder

    store = store_folder(setup.base_dir, curves_dir)
    if is_database(store) or (curve is not None and is_database(curve.path)):
        return None
    machine = setup._machine.source if setup._machine is not None else None  # the profile's file, once loaded
    return (os.environ.get("RBCNC_CURVES"), _stat(machine), _stat(setup.curve_path), _stat(store),
            _stat(curve.path if curve is not None else None))


def _same_block(a: Block, b: Block) -> bool:
    return a.line == b.line and a.source == b.source


def start(kept: Kept | None, program: Program, path: str, options: object,
          would_give: dict[str, int], curves_dir: str | None) -> Resume | None:
    """Where to resume the compile of ``program`` from ``kept``; None: compile from the start."""
    if kept is None or not kept.checkpoints or kept.path != path or kept.options != options \
            or kept.would_give != would_give or not straight(program):
        return None
    old, new = kept.blocks, program.blocks
    changed = 0
    limit = min(len(old), len(new))
    while changed < limit and _same_block(old[changed], new[changed]):
        changed += 1  # the same blocks throughout (a change in the parse alone): from the last checkpoint
    for checkpoint in reversed(kept.checkpoints):
        if checkpoint.pc <= changed and checkpoint.reads_to < changed:
            if checkpoint.world is None or world(checkpoint.setup, curves_dir, checkpoint.curve) != checkpoint.world:
                return None
            after = None
            if len(old) == len(new):  # the same blocks after the change: the state may meet the earlier one's
                after = len(new) - 1
                while after >= changed and _same_block(old[after], new[after]):
                    after -= 1
            return Resume(checkpoint, kept, after, {c.pc: c for c in kept.checkpoints if c.pc > checkpoint.pc})
    return None
