"""Execution of a parsed program into the canon.

Like LinuxCNC's interpreter: one block at a time, O-word control flow follows
the table that ``rbcnc.interp.structure`` built, and every problem is a
diagnostic.  Each block is planned, then committed (grbl's
``gc_execute_line``): planning assigns every word to its code (the table in
``codes.py``), runs every check and builds a :class:`~.draft.Draft` without
changing anything; only ``_commit`` changes the modal state, the position and
the canon.  A rejected block therefore leaves the state exactly as it was, and
the run goes on from there, so independent errors are all found.  Checking is
this same run: ``rbcnc check`` stops before the canon reaches a machine.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

from rbcnc import canon
from rbcnc.canon import Op
from rbcnc.lang.ast import Assign, Block, Computed, Const, Hole, NamedParam, OWord, Setup, Words
from rbcnc.lang.diagnostics import CallSite, Diagnostic
from rbcnc.lang.parser import Program
from rbcnc.text.suggest import did_you_mean

from . import setup as setup_statements
from .codes import AXIS_WORDS, G_CODES, INCH, LENGTH_AXES, M_CODES, TABLE, Code, owners
from .draft import Draft, Modal, Rolling, Segments, Span, WordMap, sequence_number
from .errors import BlockError
from .expressions import Evaluator, numbered_index
from .params import Parameters
from .structure import COMPUTED, Link, analyse, show
from .words import EXPRESSION, Plain, WordsPrep, prepare

if TYPE_CHECKING:  # (curves and cycles are imported by the first cycle: start-up does not pay for them)
    from rbcnc.machine.profile import MachineProfile

    from .curves import CurveChoice
    from .records import Explanation
    from .resume import Checkpoint, Kept, Resume

MAX_CALL_DEPTH = 64
_MOTIONS = {1.0: 1, 0.0: 0}  # a plain block's G number -> its motion code (-0.0 is 0.0; any other: the general path)
MAX_DIAGNOSTICS = 10_000  # kept per run (text output prints the first 200 per file)


def resume_module() -> ModuleType:
    """interp/resume.py, imported by the first compile that keeps checkpoints (the language server's, the
    console's): a one-off check does not pay for its records at start-up."""
    from . import resume

    return resume


@dataclass(slots=True)
class Options:
    block_delete: bool = False
    max_iterations: int = 100_000
    curves_dir: str | None = None  # the curve store (else RBCNC_CURVES, else curves/ beside the program)
    max_work: int = 5_000_000  # expression nodes + blocks + operations a run may spend, all told
    allow_paths: tuple[str, ...] = ()  # more folders a program may name files in (--allow-path)
    confine: str | None = None  # the one folder it may name files in, besides the profile library (the console)


@dataclass(slots=True)
class Frame:
    sub: str  # label, e.g. "<frame>"
    return_pc: int
    call_line: int
    call_col: int
    loops: dict[int, int] = field(default_factory=dict)  # loop pc -> iterations (or repeats left)
    repeats: int = -1  # an M98 subprogram's runs still to come (L); -1: an O-word call
    start_pc: int = 0  # an M98 subprogram's O block


def node_count(node: Any) -> int:
    """Expression nodes in a block's AST (its share of the work budget)."""
    if node is None or isinstance(node, (str, int, float, bool)):
        return 0
    fields = getattr(type(node), "_fields", None)  # an AST node (a NamedTuple)
    if fields is None:
        return sum(node_count(item) for item in node) if isinstance(node, (tuple, list)) else 0
    return 1 + sum(node_count(getattr(node, name)) for name in fields)


_NO_LINK = Link("")


class _Stop(Exception):
    """Program end (M2/M30) or a fatal error: the run is over."""


class Interpreter:
    def __init__(self, program: Program, options: Options | None = None, base_dir: str = ".",
                 checkpoints: bool = False) -> None:
        self.program = program
        self.options = options or Options()
        self.ops: list[Op] = []
        self.diagnostics: list[Diagnostic] = []
        self._seen: set[tuple[Any, ...]] = set()
        self.params = Parameters()
        self.evaluator = Evaluator(self.params)
        self.modal = Modal()
        self.setup = setup_statements.SetupState(base_dir, allow=tuple(self.options.allow_paths),
                                                 confine=self.options.confine)
        self._work = self.options.max_work - program.work  # what parsing spent comes off the same budget
        self._ops_counted = 0
        self._weights: dict[int, int] = {}  # id(template) -> its expression nodes + 1
        self.position: dict[str, float] = {"Z": 0.0, "X1": 0.0, "X2": 0.0, "P": 0.0}
        self.moved = False
        self.rejected: dict[str, int] = {}  # what a rejected block would have given -> its line
        self.open_span: Span | None = None  # the last G72 that rolled to its default end
        self.rolling: Rolling | None = None  # a continuous pass under way (cycles._continuous)
        self.frames: list[Frame] = []
        self._prep: dict[int, WordsPrep] = {}
        self._budget = 10 * self.options.max_iterations
        self._main_loops: dict[int, int] = {}
        self.curve: CurveChoice | None = None  # chosen at the first cycle that needs a radius
        self.explanations: dict[int, Explanation] = {}  # op index -> its explanation
        self.segments: Segments = Segments()  # in program order, indexed by where they lie
        self.pc = 0
        self.current_block: Block | None = None
        self.reads_to = -1  # the furthest block looked ahead at so far (a checkpoint adds the blocks run)
        self.checkpoints: list[Checkpoint] | None = [] if checkpoints else None  # to resume a changed program from
        self._rejoin: Resume | None = None  # resumed: the earlier compile, whose state this run may meet again
        self._world: tuple[tuple[Any, ...], Any] | None = None  # ((setup, profile, curve), the files they came from)
        self._jump: int | None = None  # the block an M98 or M99 just committed sends the run to

    # ------------------------------------------------------------------ diagnostics
    def call_chain(self) -> tuple[CallSite, ...]:
        return tuple(CallSite(f.sub.strip("<>"), f.call_line, f.call_col) for f in reversed(self.frames))

    def report(self, block: Block, error: BlockError) -> None:
        block = error.block or block
        message, hint = error.message, error.hint
        if error.causes and all(cause in self.rejected for cause in error.causes):
            # a follow-on of an earlier rejected block: said once, at its first place
            follow_on = ("follow-on", error.code, error.causes)
            if follow_on in self._seen:
                return
            self._seen.add(follow_on)
            because = ", ".join(f"{_cause(cause)} at line {self.rejected[cause]}" for cause in error.causes)
            message = f"{message}: {because} was rejected"
            hint = f"fix line {self.rejected[error.causes[0]]} first; this follows from it"
        elif error.code == "E504" and error.causes:  # setup never given: said once, for every cycle it holds up
            missing = ("missing", error.causes)
            if missing in self._seen:
                return
            self._seen.add(missing)
            message += "; every cycle after it needs it too (said here once)"
        diag = Diagnostic(error.code, block.line, block.column(error.col), message, hint, self.call_chain())
        key = diag.key()
        if key in self._seen:
            return
        self._seen.add(key)
        if len(self.diagnostics) < MAX_DIAGNOSTICS:
            self.diagnostics.append(diag)
        if len(self.diagnostics) >= MAX_DIAGNOSTICS or error.fatal:
            raise _Stop

    # ------------------------------------------------------------------ running
    def run(self, resume: Resume | None = None) -> list[Op]:
        """Run the program; with ``resume`` (interp/resume.py), from a checkpoint of an earlier compile of it."""
        if self.checkpoints is not None and not resume_module().straight(self.program):
            self.checkpoints = None
        for diag in self.program.diagnostics:  # a line that did not parse but sets a parameter: what reads it follows
            if diag.is_error and 1 <= diag.line <= len(self.program.lines):
                setting = _SETS.match(self.program.lines[diag.line - 1])
                if setting:
                    self.rejected.setdefault(f"#<{''.join(setting.group(1).split()).lower()}>", diag.line)
        structure = analyse(self.program.blocks, self.options.block_delete)
        self.diagnostics.extend(structure.diagnostics)
        if structure.diagnostics:
            return self.ops
        if resume is not None:
            self._restore(resume.checkpoint, resume.kept)
            self._rejoin = resume if resume.after is not None else None
        self.links = structure.links
        self.subs = structure.subs
        self.subprograms = structure.subprograms
        self.labels = structure.labels
        old_limit = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old_limit, 20_000))  # deep (but bounded) expressions
        try:
            self._loop(resume.checkpoint.pc if resume is not None else 0)
        except _Stop:
            pass
        finally:
            sys.setrecursionlimit(old_limit)
        if self.rolling is not None and self.current_block is not None:  # the program ended inside a pass
            self._close_rolling(self.current_block)
        return self.ops

    def _loop(self, pc: int = 0) -> None:
        blocks = self.program.blocks
        count = len(blocks)
        block_delete = self.options.block_delete
        words_block = self._words
        weights = self._weights
        ops = self.ops
        checkpoints = self.checkpoints
        every = resume_module().spacing(self.program) if checkpoints is not None else 0
        while pc < count:
            if checkpoints is not None and pc % every == 0 and (not checkpoints or checkpoints[-1].pc < pc):
                rejoin = self._rejoin
                if rejoin is not None and rejoin.after is not None and pc > rejoin.after and pc in rejoin.by_pc \
                        and self._same_state(rejoin.by_pc[pc], rejoin.kept):
                    self._take_rest(rejoin.by_pc[pc], rejoin.kept)
                    raise _Stop
                self._checkpoint(pc)
            block = blocks[pc]
            template = block.template
            if pc + 1 < count and template.body.__class__ is Words and not block.messages \
                    and blocks[pc + 1].template.body.__class__ is Words:
                taken = self._run_of_plain(pc, (pc // every + 1) * every if every else count)
                if taken:
                    pc += taken
                    continue
            self.pc = pc
            self.current_block = block
            self.params.line = block.line
            if template.delete and block_delete:
                pc += 1
                continue
            weight = weights.get(id(template))
            if weight is None:
                weight = weights[id(template)] = 1 + node_count(template.body)
            emitted = len(ops)  # the operations made since the last block are spent too (a cycle makes many)
            self._work -= weight + emitted - self._ops_counted
            self._ops_counted = emitted
            if self._work < 0:
                self._out_of_work(block)
            if block.messages:
                for message in block.messages:
                    text = message.text if message.kind == "MSG" else self._with_values(message.text)
                    self.ops.append(Op(canon.MESSAGE, block.line, message=text, block=block, block_col=message.col,
                                       origin=None if message.kind == "MSG" else message.kind))
            body = template.body
            try:
                if isinstance(body, Words):
                    words_block(block, body)
                    if self._jump is not None:
                        pc, self._jump = self._jump, None
                        continue
                elif isinstance(body, OWord):
                    pc = self._oword(pc, block, body)
                    continue
                elif isinstance(body, Assign):
                    self._assign(block, body)
                elif isinstance(body, Setup):
                    self._setup(block, body)
            except BlockError as error:
                for cause in self._would_give(block):
                    self.rejected.setdefault(cause, block.line)
                self.report(block, error)
            pc += 1

    # ------------------------------------------------------------------ blocks
    def _value(self, node: Any, block: Block) -> float:
        return self.evaluator.value(node, block.numbers)

    def _assign(self, block: Block, body: Assign) -> None:
        value = self.evaluator.value(body.value, block.numbers)
        target = body.target
        if isinstance(target, NamedParam):
            self.params.write_named(target.name, value, target.col)
            if self.rejected:
                self.rejected.pop(f"#<{target.name}>", None)
        else:
            index = numbered_index(self.evaluator.value(target.number, block.numbers), target.col)
            self.params.numbered[index] = value

    def _setup(self, block: Block, body: Setup) -> None:
        """Plan the statement on a copy of the setup; commit by putting the copy in place."""
        keyword = body.keyword
        if keyword == "RADIUS":  # which face the radii measure: it may change between cycles
            planned = replace(self.setup)
            setup_statements.apply(planned, body, lambda node: self._value(node, block), block.line, self.modal.scale)
            self.setup = planned
            return
        if keyword in self.setup.lines:
            raise BlockError(
                "E501",
                body.col,
                f"{keyword} was already given at line {self.setup.lines[keyword]}",
                "give each setup statement once",
            )
        if self.moved:
            raise BlockError(
                "E502",
                body.col,
                f"{keyword} comes after the first motion",
                "put setup statements before any motion or cycle",
            )
        planned = replace(self.setup, lines=dict(self.setup.lines))
        setup_statements.apply(planned, body, lambda node: self._value(node, block), block.line, self.modal.scale)
        self.setup = planned
        self.rejected.pop(keyword, None)

    def _words(self, block: Block, body: Words) -> None:
        prep = self._prep.get(id(body))
        if prep is None:
            prep = self._prep[id(body)] = prepare(body)
        if prep.error is not None:
            raise prep.error
        plain = prep.plain
        if plain is not None and not self.rejected and self.rolling is None:
            modal = self.modal
            if modal.scale == 1.0 and not modal.incremental and self._plain(block, plain, modal):
                return
        numbers = block.numbers
        value = self.evaluator.value
        codes: dict[str, tuple[Code, int]] = {}
        for table, words, letter in ((G_CODES, prep.g, "G"), (M_CODES, prep.m, "M")):
            for node, col in words:
                number = numbers[node.slot] if node.__class__ is Hole else value(node, numbers)
                code = table.get(int(number)) if number.is_integer() else None
                if code is None:
                    raise _unknown_code(letter, number, col)
                group = code.group
                if group in codes:
                    other = codes[group][0]
                    raise BlockError(
                        "E404",
                        col,
                        f"{other.name} and {code.name} are both in the {group} group",
                        "one code per modal group in a block",
                    )
                codes[group] = (code, col)
        words_in: dict[str, tuple[float, int]] = {}
        for letter, node, col in prep.other:
            words_in[letter] = (numbers[node.slot] if node.__class__ is Hole else value(node, numbers), col)
        if prep.simple and not prep.m and "cycle" not in codes and "non-modal" not in codes:
            if self.rolling is not None:  # a move ends a continuous pass (checked first: a rejected move keeps it)
                self._motion_block(block, codes, words_in, close=True)
                return
            self._motion_block(block, codes, words_in)
        else:
            self._commit(block, self._plan(block, codes, words_in))

    # ------------------------------------------------------------------ the common block, planned and committed inline
    def _motion_block(self, block: Block, codes: dict[str, tuple[Code, int]], words: WordMap,
                      close: bool = False) -> None:
        """Modal codes, feed and one move of Z X1 X2 U: every check first, then the changes (``close``: a
        continuous pass under way ends first)."""
        modal = self.modal
        units = codes.get("units")
        distance = codes.get("distance")
        motion = codes.get("motion")
        scale = modal.scale if units is None else (INCH if units[0].number == 20 else 1.0)
        incremental = modal.incremental if distance is None else distance[0].number == 91
        feed = modal.feed
        if "F" in words:
            feed = _feed_word(words["F"], scale)
        code = None
        if "Z" in words or "X1" in words or "X2" in words or "U" in words:
            code = motion[0].number if motion is not None else modal.motion
            if code is None:
                raise _no_motion(words)
            if code == 1:
                if "U" in words:
                    raise BlockError("E405", words["U"][1], "U is not used by G1", "move U with G0")
                col = motion[1] if motion else 0
                _g1_ready(words, feed, col)
        # commit
        modal.scale, modal.incremental, modal.feed = scale, incremental, feed
        if close:
            self._close_rolling(block)
        rejected = self.rejected
        if motion is not None:
            modal.motion = motion[0].number
            if rejected:
                rejected.pop("motion", None)
        if rejected and "F" in words:
            rejected.pop("feed", None)
        if code is not None:
            axes = _targets(words, scale, incremental, self.position, self.setup)
            col = motion[1] if motion else 0
            seq_node = block.template.seq
            seq = None if seq_node is None else int(block.numbers[seq_node.slot] if isinstance(seq_node, Hole)
                                                    else seq_node.value)
            if code == 0:
                op = Op(canon.RAPID, block.line, axes, None, seq=seq, origin="G0", block=block,
                        block_col=col or words[axes[0][0]][1])
            else:
                op = Op(canon.FEED, block.line, axes, feed, seq=seq, origin="G1", block=block,
                        block_col=col or words["Z"][1])
            self.ops.append(op)
            position = self.position
            for axis, value in axes:
                position[axis] = value
            self.moved = True

    def _plain(self, block: Block, plain: Plain, modal: Modal) -> bool:
        """A plain G0/G1 block (interp/words.Plain) under G21 G90 with nothing rejected: what _motion_block
        does, in one step.  False, having changed nothing, where its values need the general path: a G
        other than 0 or 1, a feed that is not positive, or a move that one of its checks refuses."""
        numbers = block.numbers
        g = plain.g
        if g is None:
            code = modal.motion
        else:
            slot, value = g
            code = _MOTIONS.get(numbers[slot] * value if slot >= 0 else value)
            if code is None:
                return False
        feed = modal.feed
        evaluate = self.evaluator.value
        if plain.feed is not None:
            slot, value = plain.feed
            if slot >= 0:
                feed = numbers[slot] * value
            elif slot == EXPRESSION:
                try:
                    feed = evaluate(value, numbers)
                except BlockError:  # said by the general path, in its order of the words
                    return False
            else:
                feed = value
            if not feed > 0:
                return False
        axes = plain.axes
        if axes:
            if code is None or (code == 1 and (plain.u or not plain.z or feed is None)):
                return False
            pick = plain.pick
            if pick is not None:
                targets = tuple(zip(plain.names, pick(numbers)))
            else:
                try:
                    targets = tuple([(axis, numbers[slot] * value if slot >= 0 else value if slot != EXPRESSION
                                      else evaluate(value, numbers)) for axis, slot, value in axes])
                except BlockError:  # said by the general path, in its order of the words
                    return False
            seq_node = block.template.seq
            seq = None if seq_node is None else int(block.literal(seq_node))
            # Op._make: the record's fields in order, without the keyword call (a tenth of this path)
            if code == 0:
                op = Op._make((canon.RAPID, block.line, targets, None, None, None, False, seq, "G0", block,
                               plain.g_col or plain.first_col, None, False, None))
            else:
                op = Op._make((canon.FEED, block.line, targets, feed, None, None, False, seq, "G1", block,
                               plain.g_col or plain.z_col, None, False, None))
            self.ops.append(op)
            position = self.position
            for axis, target in targets:
                position[axis] = target
            self.moved = True
        modal.feed = feed
        if g is not None:
            modal.motion = code
        return True

    def _run_of_plain(self, pc: int, limit: int) -> int:
        """Blocks ``pc``… each a plain G0/G1 (words.Plain) that moves, of one shape or of several (moves that
        alternate X1 and X2, or give F now and then): each taken by :meth:`_plain`, with the loop's accounting
        done once for each stretch of one shape, and its dispatch skipped.  A program from a drawing is
        thousands of such lines.  The run ends before ``limit`` (the next checkpoint); at a block with a
        message, of a shape the loop has not met yet (it prepares it), or that is not such a move; at the
        first block :meth:`_plain` leaves to the general path (it changed nothing); and before the block where
        the work budget runs out (the loop then says so there).  How many were taken (0: none, and the loop
        takes ``pc`` itself)."""
        modal = self.modal
        if self.rejected or modal.scale != 1.0 or modal.incremental or self.rolling is not None:
            return 0
        blocks = self.program.blocks
        preps, weights = self._prep, self._weights
        block_delete = self.options.block_delete
        work = self._work
        owed = len(self.ops) - self._ops_counted  # operations made since the loop last charged: the first block pays
        take = self._plain
        template = plain = None
        taken = begun = pc  # begun: the first block of the stretch of one shape not yet charged
        first = weight = 0
        end = limit
        while taken < end:
            block = blocks[taken]
            if block.template is not template:  # a stretch of another shape: charge the one before, then look
                if taken > begun:
                    work -= first + (taken - begun - 1) * (weight + 1)
                    owed = 1  # a plain move makes one operation
                begun = taken
                template = block.template
                body = template.body
                prep = preps.get(id(body)) if body.__class__ is Words else None
                found = weights.get(id(template))
                if prep is None or found is None or prep.plain is None or not prep.plain.axes \
                        or prep.error is not None or (template.delete and block_delete):
                    break
                plain, weight = prep.plain, found
                # each block charges its weight and the operations the one before it made
                first = weight + owed
                if work < first:
                    break  # the loop says so at this block
                end = min(limit, taken + (work - first) // (weight + 1) + 1)
            if block.messages or not take(block, plain, modal):  # type: ignore[arg-type]  # (set with template)
                break
            taken += 1
        if taken > begun:
            work -= first + (taken - begun - 1) * (weight + 1)
        count = taken - pc
        if count == 0:
            return 0
        self._work = work
        self._ops_counted = len(self.ops) - 1
        self.pc = taken - 1
        self.current_block = blocks[taken - 1]
        return count

    def _emit(self, block: Block, kind: str, col: int, **fields: Any) -> None:
        op = Op(kind, block.line, seq=sequence_number(block), block=block, block_col=col, **fields)
        self.ops.append(op)
        position = self.position
        for axis, value in op.axes:
            position[axis] = value

    # ------------------------------------------------------------------ plan, then commit
    def _plan(self, block: Block, codes: dict[str, tuple[Code, int]], words: WordMap) -> Draft:
        """Assign every word to its code, run every check and plan the block's effects; change nothing."""
        modal = self.modal
        units = codes.get("units")
        distance = codes.get("distance")
        motion = codes.get("motion")
        cycle = codes.get("cycle")
        nonmodal = codes.get("non-modal")
        if cycle is not None and motion is not None:
            raise BlockError(
                "E404", cycle[1], f"{motion[0].name} and {cycle[0].name} both move the machine",
                "put the cycle in a block of its own",
            )
        present = [code for code, _ in codes.values()]
        axis_code: Code | None = motion[0] if motion is not None else None  # the motion code of the axis words
        has_axes = False
        for letter, (_, col) in words.items():
            if letter == "F":
                continue
            claims = [code for code in present if letter in code.words]
            if len(claims) > 1:
                raise BlockError(
                    "E406", col, f"{letter} is claimed by both {claims[0].name} and {claims[1].name}", "split the block"
                )
            if claims:
                has_axes = has_axes or claims[0].group == "motion"
                continue
            if letter in AXIS_WORDS:
                if cycle is not None:
                    raise BlockError("E405", col, f"{letter} is not used by {cycle[0].name}",
                                     "cycles move the axes themselves")
                if nonmodal is not None and nonmodal[0].number == 28:
                    raise BlockError("E405", col, f"{letter} is not used by G28",
                                     "G28 homes the side rolls, lower roll and clamp")
                if motion is not None:  # G1 with U or P
                    raise BlockError("E405", col, f"{letter} is not used by {motion[0].name}", _axis_hint(letter))
                if modal.motion is None:
                    raise BlockError("E407", col, f"{letter} with no motion mode in force",
                                     "give G0 or G1 in this block", causes=("motion",))
                axis_code = G_CODES[modal.motion]
                if letter not in axis_code.words:
                    raise BlockError("E405", col, f"{letter} is not used by {axis_code.name} (in force)",
                                     _axis_hint(letter))
                has_axes = True
                continue
            used_by = " or ".join(code.name for code in owners(letter))
            where = cycle[0].name if cycle is not None else "any code in this block"
            raise BlockError("E405", col, f"{letter} is not used by {where}", f"{letter} belongs to {used_by}")

        scale = modal.scale if units is None else (INCH if units[0].number == 20 else 1.0)
        incremental = modal.incremental if distance is None else distance[0].number == 91
        feed = _feed_word(words["F"], scale) if "F" in words else modal.feed
        planned = Modal(scale, incremental, motion[0].number if motion is not None else modal.motion, feed)
        draft = Draft(block, self.setup, planned, self.position, self.segments, self.curve, self._choose_curve,
                      self._following_end2, self.open_span, self.rolling, self._next_continues)
        draft.codes = tuple(present)
        draft.words = words
        steps = [item for item in codes.values() if item[0].group != "motion"]
        if has_axes and axis_code is not None:
            steps.append((axis_code, motion[1] if motion is not None else 0))
        steps.sort(key=lambda item: item[0].order)  # the execution order within a block (codes.ORDER)
        for code, col in steps:
            group = code.group
            if group == "motion":
                self._plan_motion(draft, code.number, col, words)
            elif group == "clamp":
                self._plan_clamp(draft, code.number, col, words)
            elif group == "non-modal":
                self._plan_nonmodal(draft, code.number, col, words)
            elif group == "cycle":
                from .cycles import plan_cycle

                plan_cycle(draft, code.number, col, words)
            elif group == "stop":
                if code.number in (0, 1):
                    draft.emit(canon.STOP, col, optional=code.number == 1, origin=code.name)
                else:
                    draft.emit(canon.END, col, origin=code.name)
                    draft.end = True
            elif group == "subprogram":
                draft.jump = self._plan_subprogram(code.number, col, words)
        return draft

    def _plan_clamp(self, draft: Draft, number: int, col: int, words: WordMap) -> None:
        machine = draft.machine  # clamping is not motion: setup statements may still follow
        if number == 10:
            force = machine.default_clamp_force
            if "P" in words:
                force, pcol = words["P"]
                if not force > 0:
                    raise BlockError("E412", pcol, f"M10 P{force:g}: a clamp force is positive, kN")
            draft.emit(canon.CLAMP, col, axes=canon.ordered({"U": 0.0, "P": force}), origin="M10")
        else:
            draft.emit(canon.UNCLAMP, col, axes=canon.ordered({"U": machine.open_position, "P": 0.0}), origin="M11")

    def _plan_nonmodal(self, draft: Draft, number: int, col: int, words: WordMap) -> None:
        if number == 4:
            if "P" not in words:
                raise BlockError("E411", col, "G4 needs P, the dwell in seconds")
            seconds, pcol = words["P"]
            if seconds < 0:
                raise BlockError("E412", pcol, f"G4 P{seconds:g}: a dwell cannot be negative")
            longest = draft.machine.max_dwell
            if seconds > longest:
                raise BlockError("E412", pcol, f"G4 P{seconds:g}: longer than the machine's longest dwell of {longest:g} s",
                                 "split it, or raise max_dwell in the machine profile")
            draft.emit(canon.DWELL, col, seconds=seconds, origin="G4")
            return
        machine = draft.machine
        draft.moved = True
        targets = home_targets(machine)
        draft.emit(canon.HOME, col, axes=canon.ordered(targets), origin="G28")

    def _plan_motion(self, draft: Draft, number: int, col: int, words: WordMap) -> None:
        modal = draft.modal
        if number == 1:
            _g1_ready(words, modal.feed, col)
        axes = _targets(words, modal.scale, modal.incremental, draft.position, draft.setup)
        draft.moved = True
        if number == 0:
            draft.emit(canon.RAPID, col or words[axes[0][0]][1], axes=axes, origin="G0")
        else:
            draft.emit(canon.FEED, col or words["Z"][1], axes=axes, feed=modal.feed, origin="G1")

    def _would_give(self, block: Block) -> list[str]:
        """What a rejected block would have given later blocks: its setup keyword,
        its motion mode, its feed (worked out only for the rare rejected block)."""
        body = block.template.body
        if body.__class__ is Setup:
            return [body.keyword]
        if body.__class__ is Assign and body.target.__class__ is NamedParam:
            return [f"#<{body.target.name}>"]
        if body.__class__ is not Words:
            return []
        prep = self._prep.get(id(body)) or prepare(body)
        gives = []
        for node, _ in prep.g:
            try:
                if self.evaluator.value(node, block.numbers) in (0.0, 1.0):
                    gives.append("motion")
            except BlockError:
                pass
        for node, _ in prep.g + prep.m:
            try:
                if self.evaluator.value(node, block.numbers) in (70.0, 10.0):  # G70, M10: the clamp
                    gives.append("clamp")
                    break
            except BlockError:
                pass
        if any(letter == "F" for letter, _, _ in prep.other):
            gives.append("feed")
        return gives

    def _commit(self, block: Block, draft: Draft) -> None:
        """Apply a plan: the only place a block's effects reach the interpreter's state."""
        rejected = self.rejected
        if rejected:  # what this block gives is no longer missing
            if any(code.group == "motion" for code in draft.codes):
                rejected.pop("motion", None)
            if "F" in draft.words:
                rejected.pop("feed", None)
            if any(code.group == "clamp" or code.name == "G70" for code in draft.codes):
                rejected.pop("clamp", None)
        if self.rolling is not None and not draft.rolling_set:  # this block does not go on with the pass
            self._close_rolling(block)
        elif draft.rolling_set:
            self.rolling = draft.rolling_out
        self.modal = draft.modal
        if draft.ops:
            base = len(self.ops)
            self.ops.extend(draft.ops)
            self.position = draft.position
            for index, explanation in draft.explanations.items():
                self.explanations[base + index] = explanation
        if draft.segments:
            self.segments.extend(draft.segments)
        if draft.curve is not None:
            self.curve = draft.curve
        if draft.moved:
            self.moved = True
        if draft.span_set:
            self.open_span = draft.span
        for warning in draft.warnings:
            self.report(block, warning)
        if draft.end:
            raise _Stop
        if draft.jump is not None:
            self._jump = self._subprogram(*draft.jump)

    def _next_continues(self) -> bool:
        """The block after this one is a G72 of one pass, next in the text and so next to run: the pass goes on
        into it without the side roll going down (a continuous pass)."""
        blocks = self.program.blocks
        at = self.pc + 1
        if at >= len(blocks):
            return False
        self.reads_to = max(self.reads_to, at)
        later = blocks[at]
        body = later.template.body
        if body.__class__ is not Words or (later.template.delete and self.options.block_delete) or later.messages:
            return False
        prep = self._prep.get(id(body))
        if prep is None:
            prep = self._prep[id(body)] = prepare(body)
        if prep.error is not None or len(prep.g) != 1 or prep.m:
            return False
        node = prep.g[0][0]
        if node.__class__ not in (Hole, Const) or later.literal(node) != 72.0:
            return False
        for letter, value, _ in prep.other:
            if letter == "Q" and not (value.__class__ in (Hole, Const) and later.literal(value) == 1.0):
                return False
        return True

    def _close_rolling(self, block: Block) -> None:
        """A continuous pass whose next block did not go on with it (it was rejected, or is not a G72): the
        constant feed runs on to its segment's end and the side rolls go down, before this block's moves."""
        rolling = self.rolling
        self.rolling = None
        if rolling is None:
            return
        rate = self.modal.feed if self.modal.feed is not None else self.setup.machine.default_bending_feed
        for kind, axes, feed, origin in ((canon.FEED, {"Z": rolling.boundary}, rate, "the pass to its end"),
                                         (canon.RAPID, {"X1": 0.0, "X2": 0.0}, None, "side rolls down")):
            op = Op(kind, rolling.line, canon.ordered(axes), feed=feed, origin=f"G72 (line {rolling.line}): {origin}",
                    block=block, block_col=1)
            self.ops.append(op)
            self.position.update(axes)

    def _choose_curve(self, col: int) -> CurveChoice:
        """The curve for the cycles (its W502 goes with the block that first needs it)."""
        from .curves import choose

        return choose(self.setup, self.options.curves_dir, col)

    def _following_end2(self) -> tuple[float | None, int | None]:
        """The straight edge of the next G71 E2 in the program text, its words evaluated
        with the parameters as they stand now (a value that cannot be evaluated yet
        is passed over; the G71 E2 itself says so when it is reached: W504)."""
        blocks = self.program.blocks
        value = self.evaluator.value
        machine = self.setup.machine
        self.reads_to = len(blocks) - 1  # it may read to the end (a checkpoint before it then never resumes)
        for later in blocks[self.pc + 1 :]:
            body = later.template.body
            if body.__class__ is not Words:
                continue
            prep = self._prep.get(id(body))
            if prep is None:
                prep = self._prep[id(body)] = prepare(body)
            if not prep.g or prep.error is not None:
                continue
            letters = {letter: node for letter, node, _ in prep.other}
            if "E" not in letters:
                continue
            try:
                if not any(value(node, later.numbers) == 71.0 for node, _ in prep.g):
                    continue
                if value(letters["E"], later.numbers) != 2.0:
                    continue
                if "Q" not in letters:
                    return machine.min_margin, later.line
                return value(letters["Q"], later.numbers) * self.modal.scale, later.line
            except BlockError:
                continue
        return None, None

    def _checkpoint(self, pc: int) -> None:
        """Keep the state before block ``pc`` (interp/resume.py); the lists are kept as their lengths."""
        assert self.checkpoints is not None
        params, modal = self.params, self.modal
        setup, world = self.setup, self._world
        key = (setup, setup._machine, self.curve)  # the profile loads on the setup at first use
        if world is None or any(a is not b for a, b in zip(world[0], key)):  # the files they came from, stat'ed once
            world = self._world = (key, resume_module().world(setup, self.options.curves_dir, self.curve))
        self.checkpoints.append(resume_module().Checkpoint(
            pc, max(self.reads_to, pc - 1), len(self.ops), len(self.diagnostics), len(self.segments), self._work,
            self._ops_counted, self._budget, list(params.numbered), dict(params.globals),
            [dict(frame) for frame in params.frames], replace(modal),
            self.setup, dict(self.position), self.moved, dict(self.rejected), self.open_span, self.curve,
            set(self._seen), world[1], self.rolling))

    def _restore(self, checkpoint: Checkpoint, kept: Kept) -> None:
        """The state of ``checkpoint``, kept by an earlier compile of this program as it was before a change."""
        self.ops.extend(kept.ops[:checkpoint.ops])
        self.diagnostics.extend(kept.diagnostics[:checkpoint.diagnostics])
        self.explanations = {index: why for index, why in kept.explanations.items() if index < checkpoint.ops}
        for segment in kept.segments[:checkpoint.segments]:
            self.segments.append(segment)
        self._work = checkpoint.work + kept.work - self.program.work  # parsing the changed text spent its own
        self._ops_counted = checkpoint.ops_counted
        self._budget = checkpoint.budget
        params = self.params
        params.numbered = list(checkpoint.numbered)
        params.globals = dict(checkpoint.globals)
        params.frames = [dict(frame) for frame in checkpoint.frames]
        self.modal = replace(checkpoint.modal)  # the fast path changes the modal state in place
        self.setup = checkpoint.setup
        self.position = dict(checkpoint.position)
        self.moved = checkpoint.moved
        self.rejected = dict(checkpoint.rejected)
        self.open_span = checkpoint.open_span
        self.rolling = checkpoint.rolling
        self.curve = checkpoint.curve
        self._seen = set(checkpoint.seen)
        self.reads_to = checkpoint.reads_to
        if self.checkpoints is not None:
            self.checkpoints = [kept_one for kept_one in kept.checkpoints if kept_one.pc <= checkpoint.pc]

    def _same_state(self, old: Checkpoint, kept: Kept) -> bool:
        """This run, past the change, is where the earlier compile was at ``old``: the rest runs as it ran."""
        params = self.params
        return (len(self.ops) == old.ops and len(self.diagnostics) == old.diagnostics
                and len(self.segments) == old.segments and self._ops_counted == old.ops_counted
                and self._work == old.work + kept.work - self.program.work and self._budget == old.budget
                and self.modal == old.modal and self.position == old.position and self.moved == old.moved and self.open_span == old.open_span
                and self.rolling == old.rolling
                and self.curve is old.curve and (self.setup is old.setup or self.setup == old.setup)
                and self.rejected == old.rejected and params.numbered == old.numbered
                and params.globals == old.globals and params.frames == old.frames and self._seen == old.seen
                and self._same_segments(old, kept))

    def _same_segments(self, old: Checkpoint, kept: Kept) -> bool:
        """The segments bent since the resumed checkpoint are the earlier compile's (a later block's overlap
        warning names an earlier segment's radius)."""
        since = self._rejoin.checkpoint.segments if self._rejoin is not None else 0
        return list(self.segments[since:]) == kept.segments[since:old.segments]

    def _take_rest(self, old: Checkpoint, kept: Kept) -> None:
        """The rest of the earlier compile, from ``old`` on, as it was (its operations, diagnostics, segments,
        explanations, checkpoints and the state it ended in)."""
        self.ops.extend(kept.ops[old.ops:])
        self.diagnostics.extend(kept.diagnostics[old.diagnostics:])
        for index, why in kept.explanations.items():
            if index >= old.ops:
                self.explanations[index] = why
        for segment in kept.segments[old.segments:]:
            self.segments.append(segment)
        if kept.setup is not None:
            self.setup = kept.setup
        self.curve, self.rejected = kept.curve, dict(kept.rejected)
        self.rolling = None  # (the earlier compile ended any pass under way: its operations say so)
        reach = self.reads_to  # what the changed blocks read: the checkpoints taken over hold it too
        self.reads_to = max(reach, kept.reads_to)
        if self.checkpoints is not None:
            self.checkpoints.extend(replace(c, reads_to=max(c.reads_to, reach)) for c in kept.checkpoints
                                    if c.pc >= old.pc)

    def _out_of_work(self, block: Block) -> None:
        """The work budget is spent: an error at the innermost loop (or call) that spent it."""
        loops = self._loops()
        active = [pc for pc in loops if pc <= self.pc]
        where, col = block, getattr(block.template.body, "col", 1)
        what = "the program"
        if active:
            where = self.program.blocks[max(active)]
            col, what = _oword_of(where).col, f"the loop at line {where.line}"
        elif self.frames:
            frame = self.frames[-1]
            what, col = f"the call at line {frame.call_line}", frame.call_col
            where = next((b for b in self.program.blocks if b.line == frame.call_line), block)
        error = BlockError("E310", col, f"{what} spent the run's work budget ({self.options.max_work} expression "
                           "nodes, blocks and operations in all)", "raise --max-work if this is intended",
                           fatal=True, block=where)
        self.report(where, error)
        raise _Stop

    # ------------------------------------------------------------------ O-words
    def _spend(self, col: int) -> None:
        self._budget -= 1
        if self._budget < 0:
            raise BlockError(
                "E310",
                col,
                f"the program ran more than {10 * self.options.max_iterations} loop iterations and calls in all",
                "raise --max-iterations if this is intended",
                fatal=True,
            )

    def _loops(self) -> dict[int, int]:
        return self.frames[-1].loops if self.frames else self._main_loops

    def _iterate(self, loop_pc: int, col: int, label: str) -> None:
        loops = self._loops()
        count = loops.get(loop_pc, 0) + 1
        if count > self.options.max_iterations:
            opening = self.program.blocks[loop_pc]
            raise BlockError(
                "E308",
                _oword_of(opening).col,
                f"{show(label)} ran more than {self.options.max_iterations} iterations",
                "check its condition, or raise --max-iterations",
                fatal=True,
                block=opening,
            )
        loops[loop_pc] = count
        self._spend(col)

    def _condition(self, block: Block, word: OWord) -> bool:
        try:
            return self.evaluator.value(word.args[0], block.numbers) != 0.0
        except BlockError as error:
            error.fatal = True  # control flow cannot be followed past a bad condition
            raise

    def _oword(self, pc: int, block: Block, word: OWord) -> int:
        keyword = word.keyword
        link = self.links.get(pc, _NO_LINK)
        label = self.labels[pc]
        if keyword == "sub":
            return link[1] + 1  # definitions are skipped; they run when called
        if keyword == "call":
            return self._call(pc, block, word, label)
        if keyword in ("endsub", "return"):
            return self._return(block, word)
        if keyword == "if":
            here = pc
            while True:
                if self._condition(self.program.blocks[here], _oword_of(self.program.blocks[here])):
                    return here + 1
                following = self.links[here][1]
                if self.links[following][0] == "elseif":
                    here = following
                    continue
                return following + 1  # else: its body; endif: past it
        if keyword == "elseif":
            return link[2] + 1  # reached by falling out of a taken branch
        if keyword == "else":
            return link[2] + 1  # fell out of a taken branch
        if keyword == "endif":
            return pc + 1
        if keyword == "while":
            if link[0] == "do-while":
                do_pc = link[1]
                if self._condition(block, word):
                    self._iterate(do_pc, word.col, label)
                    return do_pc + 1
                self._loops().pop(do_pc, None)
                return pc + 1
            if self._condition(block, word):
                return pc + 1
            self._loops().pop(pc, None)
            return link[1] + 1
        if keyword == "endwhile":
            self._iterate(link[1], word.col, label)
            return link[1]
        if keyword == "do":
            self._loops()[pc] = 1  # the body runs once before its while is tested: that is iteration 1
            return pc + 1
        if keyword == "repeat":
            count = self._value(word.args[0], block)
            whole = int(count)
            if whole != count or whole < 0:
                raise BlockError(
                    "E309", word.args[0].col, f"repeat [{count:g}]: the count must be a whole number >= 0", fatal=True
                )
            if whole > self.options.max_iterations:
                raise BlockError(
                    "E308",
                    word.col,
                    f"{show(label)} repeat [{whole}] is more than {self.options.max_iterations} iterations",
                    "raise --max-iterations if this is intended",
                    fatal=True,
                )
            if whole == 0:
                return link[1] + 1
            self._budget -= whole
            if self._budget < 0:
                self._spend(word.col)
            self._loops()[pc] = whole - 1
            return pc + 1
        if keyword == "endrepeat":
            repeat_pc = link[1]
            loops = self._loops()
            left = loops.get(repeat_pc, 0)
            if left > 0:
                loops[repeat_pc] = left - 1
                return repeat_pc + 1
            loops.pop(repeat_pc, None)
            return pc + 1
        if keyword in ("break", "continue"):
            loop_pc = link[1]
            loop_link = self.links[loop_pc]
            kind = loop_link[0]
            closer = loop_link[1]
            if keyword == "break":
                self._loops().pop(loop_pc, None)
                return closer + 1
            if kind == "while":
                self._iterate(loop_pc, word.col, label)
                return loop_pc
            return closer  # do: test its while; repeat: count at endrepeat
        raise AssertionError(keyword)

    def _call(self, pc: int, block: Block, word: OWord, label: str) -> int:
        if label == COMPUTED:  # O[#<n> + 1] call: the number is the expression's value now
            value = self._value(cast(Computed, word.label).expr, block)
            if not value.is_integer() or value < 0:
                raise BlockError("E210", word.col, f"O[…] call: the subroutine's number is {value:g}, not a whole "
                                 "number", "a computed call gives the number of an O… sub")
            label = str(int(value))
        target = self.subs.get(label)
        if target is None and label in self.subprograms:
            raise BlockError("E213", word.col, f"{show(label)} is a subprogram (O{label} … M99): it is called with "
                             f"M98 P{label}", f"write M98 P{label}, or define it as {show(label)} sub … endsub")
        if target is None:
            near = did_you_mean(show(label), [show(name) for name in self.subs])
            raise BlockError(
                "E206",
                word.col,
                f"{show(label)} is not defined",
                near or f"define it with {show(label)} sub … {show(label)} endsub",
            )
        if len(self.frames) >= MAX_CALL_DEPTH:
            raise BlockError(
                "E307",
                word.col,
                f"calls nested more than {MAX_CALL_DEPTH} deep",
                "is the recursion missing its end?",
                fatal=True,
            )
        args = [self._value(arg, block) for arg in word.args]
        self._spend(word.col)
        self.params.enter(args)
        self.params.globals["_value"] = 0.0
        self.frames.append(Frame(label, pc + 1, block.line, block.column(word.col)))
        return target[0] + 1

    # ------------------------------------------------------------------ Fanuc-style subprograms (M98 / M99)
    def _plan_subprogram(self, number: int, col: int, words: WordMap) -> tuple[Any, ...]:
        """Check an M98 or M99 (nothing changes until the block commits): where it will send the run."""
        if number == 99:
            if not self.frames or self.frames[-1].repeats < 0:
                raise BlockError("E212", col, "M99 ends a subprogram; in the main program it is an error",
                                 "end the main program with M2 or M30")
            return (99, col)
        if "P" not in words:
            raise BlockError("E411", col, "M98 needs P, the number of the subprogram", "for example M98 P100 L2")
        value, pcol = words["P"]
        if not value.is_integer() or value < 0:
            raise BlockError("E414", pcol, f"M98 P{value:g}: a subprogram's number is a whole number")
        label = str(int(value))
        count = 1
        if "L" in words:
            times, lcol = words["L"]
            if not times.is_integer() or times < 0:
                raise BlockError("E412", lcol, f"M98 L{times:g}: the count is a whole number >= 0")
            if times > self.options.max_iterations:
                raise BlockError("E308", lcol, f"M98 L{int(times)} is more than {self.options.max_iterations} runs",
                                 "raise --max-iterations if this is intended")
            count = int(times)
        if label not in self.subprograms:
            if label in self.subs:
                raise BlockError("E213", pcol, f"O{label} is a subroutine (O{label} sub … endsub): it is called with "
                                 f"O{label} call", f"write O{label} call, or define it as a subprogram O{label} … M99 "
                                 "after the main program's M30")
            near = did_you_mean(f"O{label}", [f"O{name}" for name in self.subprograms])
            raise BlockError("E206", pcol, f"subprogram O{label} is not defined",
                             near or f"define it after the main program's M30: O{label} … M99")
        if count and len(self.frames) >= MAX_CALL_DEPTH:
            raise BlockError("E307", col, f"calls nested more than {MAX_CALL_DEPTH} deep",
                             "is the recursion missing its end?", fatal=True)
        return (98, col, label, count)

    def _subprogram(self, number: int, col: int, label: str = "", count: int = 1) -> int:
        """Run a committed M98 or M99: the block the run goes on at."""
        block = self.current_block
        assert block is not None
        if number == 98:
            if count == 0:  # M98 L0: not run at all
                return self.pc + 1
            self._spend(col)
            start = self.subprograms[label][0]
            self.params.enter_subprogram()
            self.frames.append(Frame(label, self.pc + 1, block.line, block.column(col), repeats=count - 1,
                                     start_pc=start))
            return start + 1
        frame = self.frames[-1]
        if frame.repeats > 0:  # M98 L…: the next run, afresh
            frame.repeats -= 1
            frame.loops.clear()
            self.params.frames[-1].clear()
            self._spend(col)
            return frame.start_pc + 1
        self.frames.pop()
        self.params.leave_subprogram()
        return frame.return_pc

    def _with_values(self, text: str) -> str:
        """A DEBUG or PRINT text with each ``#n``, ``#<name>`` and ``#<_name>`` replaced by its value, as
        LinuxCNC prints them: ``%lf`` (six decimals) unless ``%d``, ``%f`` (four) or ``%.Nf`` before it says
        otherwise for what follows; ``######`` for a parameter that is not set or does not exist."""
        out: list[str] = []
        form = "%f"
        at, end = 0, len(text)
        params = self.params
        while at < end:
            char = text[at]
            if char == "%":
                following = text[at + 1:at + 2]
                if following == "d":
                    form, at = "%.0f", at + 2
                elif following == "f":
                    form, at = "%.4f", at + 2
                elif following == "." and text[at + 2:at + 3].isdigit() and text[at + 3:at + 4] == "f":
                    form, at = f"%.{text[at + 2]}f", at + 4
                else:
                    out.append(char)
                    at += 1
                continue
            if char != "#":
                out.append(char)
                at += 1
                continue
            at += 1
            value: float | None = None
            if at < end and text[at].isdigit():
                first = at
                while at < end and text[at].isdigit():
                    at += 1
                index = int(text[first:at])
                value = params.numbered[index] if 1 <= index <= len(params.numbered) - 1 else None
            elif at < end and text[at] == "<":
                close = text.find(">", at)
                if close < 0:
                    out.append("#")
                    continue
                name = "".join(text[at + 1:close].split()).lower()
                at = close + 1
                value = params.read_named(name, 0) if name and params.is_set(name) else None
            else:
                out.append("#")
                continue
            if value is None:
                out.append("######")
                continue
            shown = form % (0.0 if abs(value) < 1e-6 else value)
            out.append(shown if len(shown) < 30 else "######")
        return "".join(out)

    def _return(self, block: Block, word: OWord) -> int:
        if word.args:
            self.params.globals["_value"] = self._value(word.args[0], block)
            self.params.globals["_value_returned"] = 1.0
        else:
            self.params.globals["_value_returned"] = 0.0
        if not self.frames:  # endsub reached in the main flow cannot happen: subs are skipped
            raise BlockError("E208", word.col, "return outside a subroutine")
        frame = self.frames.pop()
        self.params.leave()
        return frame.return_pc


# ---------------------------------------------------------------------- checks shared by both paths
def _oword_of(block: Block) -> OWord:
    """The O-word of a block the structure table says is one."""
    return cast(OWord, block.template.body)


_SETS = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*\d+[ \t]+)?#[ \t]*<([^>\n]*)>[ \t]*=")  # `#<r> = …`


def _cause(cause: str) -> str:
    return {"motion": "the G0/G1", "feed": "the F", "clamp": "the clamp (G70 or M10)"}.get(cause, cause)


def _unknown_code(letter: str, number: float, col: int) -> BlockError:
    shown = f"{letter}{number:g}"
    known = [code.name for code in TABLE if code.letter == letter]
    hint = did_you_mean(shown, known, cutoff=0.5)
    return BlockError("E403", col, f"{shown} is not a code of .rbp",
                      f"{hint} The codes are in docs/language.md" if hint else "see the code table in docs/language.md")


def _feed_word(word: tuple[float, int], scale: float) -> float:
    feed, col = word
    if not feed > 0:
        raise BlockError("E410", col, f"F{feed:g} is not a feed rate", "a feed rate is positive, mm/min (in/min under G20)")
    return feed * scale


def _no_motion(words: WordMap) -> BlockError:
    first = next(axis for axis in LENGTH_AXES if axis in words)
    return BlockError("E407", words[first][1], f"{first} with no motion mode in force", "give G0 or G1 in this block",
                      causes=("motion",))


def _g1_ready(words: WordMap, feed: float | None, col: int) -> None:
    if "Z" not in words:
        raise BlockError("E408", col or next(iter(words.values()))[1], "G1 needs Z",
                         "a G1 feeds the profile: give its Z target")
    if feed is None:
        raise BlockError("E409", col or words["Z"][1], "G1 with no feed rate in force",
                         "give F (mm/min) in this block or before it", causes=("feed",))


def _axis_hint(letter: str) -> str:
    return "set the clamp force with M10 P… or G0 P…" if letter == "P" else f"move {letter} with G0"


def _targets(words: WordMap, scale: float, incremental: bool, position: dict[str, float],
             setup: setup_statements.SetupState) -> tuple[tuple[str, float], ...]:
    """The absolute targets of a G0/G1's axis words (lengths scaled; P is kN in any unit)."""
    if incremental:
        targets = []
        for axis in AXIS_WORDS:
            if axis in words:
                here = position.get(axis)
                if here is None:  # U starts open: that is the machine's to say
                    here = setup.machine.open_position
                targets.append((axis, words[axis][0] * (scale if axis != "P" else 1.0) + here))
        return tuple(targets)
    if scale == 1.0:
        return tuple((axis, words[axis][0]) for axis in AXIS_WORDS if axis in words)
    return tuple((axis, words[axis][0] * (scale if axis != "P" else 1.0)) for axis in AXIS_WORDS if axis in words)


def home_targets(machine: MachineProfile) -> dict[str, float]:
    """G28: side rolls to 0, lower roll open, clamp released; Z stays."""
    return {"X1": 0.0, "X2": 0.0, "U": machine.open_position, "P": 0.0}
