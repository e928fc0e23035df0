"""Execution of a parsed program into the canon.

Like LinuxCNC's interpreter: one block at a time, a bad block is thrown away
whole (grbl), O-word control flow follows the table that
``rbcnc.interp.structure`` built, and every problem is a diagnostic.  Checking
is this same run: ``rbcnc check`` stops before the canon reaches a machine.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

from rbcnc import canon
from rbcnc.canon import Op
from rbcnc.lang.ast import Assign, Block, Hole, NamedParam, OWord, Setup, Words
from rbcnc.lang.diagnostics import CallSite, Diagnostic
from rbcnc.lang.parser import Program

from . import setup as setup_statements
from .codes import AXIS_WORDS, CYCLE_WORDS, G_GROUPS, INCH, LENGTH_AXES, M_GROUPS
from .errors import BlockError
from .expressions import Evaluator, numbered_index
from .params import Parameters
from .structure import analyse, show
from .words import WordsPrep, prepare

MAX_CALL_DEPTH = 64
MAX_DIAGNOSTICS = 200


@dataclass(slots=True)
class Options:
    block_delete: bool = False
    max_iterations: int = 100_000
    curves_dir: str | None = None  # the curve store (else RBCNC_CURVES, else curves/ beside the program)
    max_work: int = 5_000_000  # expression nodes + blocks + operations a run may spend, all told
    allow_paths: tuple = ()  # more folders a program may name files in (--allow-path)


@dataclass(slots=True)
class Frame:
    sub: str  # label, e.g. "<frame>"
    return_pc: int
    call_line: int
    call_col: int
    loops: dict = field(default_factory=dict)  # loop pc -> iterations (or repeats left)


@dataclass(slots=True)
class Modal:
    """The modal state (spec §7); lengths are held in mm."""

    scale: float = 1.0  # G21 mm; G20 inch -> 25.4
    incremental: bool = False  # G91
    motion: int | None = None  # 0 or 1
    feed: float | None = None  # mm/min


def node_count(node) -> int:
    """Expression nodes in a block's AST (its share of the work budget)."""
    if node is None or isinstance(node, (str, int, float, bool)):
        return 0
    if isinstance(node, (tuple, list)):
        return sum(node_count(item) for item in node)
    fields = getattr(node, "__dataclass_fields__", None)
    if fields is None:
        return 0
    return 1 + sum(node_count(getattr(node, name)) for name in fields)


class _Stop(Exception):
    """Program end (M2/M30) or a fatal error: the run is over."""


class Interpreter:
    def __init__(self, program: Program, options: Options | None = None, base_dir: str = ".") -> None:
        self.program = program
        self.options = options or Options()
        self.ops: list[Op] = []
        self.diagnostics: list[Diagnostic] = []
        self._seen: set = set()
        self.params = Parameters()
        self.evaluator = Evaluator(self.params)
        self.modal = Modal()
        self.setup = setup_statements.SetupState(base_dir, allow=tuple(self.options.allow_paths))
        self._work = self.options.max_work
        self._ops_counted = 0
        self._weights: dict[int, int] = {}  # id(template) -> its expression nodes + 1
        self.position: dict[str, float] = {"Z": 0.0, "X1": 0.0, "X2": 0.0, "P": 0.0}
        self.moved = False
        self.frames: list[Frame] = []
        self._prep: dict[int, WordsPrep] = {}
        self._budget = 10 * self.options.max_iterations
        self._main_loops: dict = {}
        self.curve = None  # the CurveChoice, chosen at the first cycle that needs a radius
        self.explanations: dict = {}  # op index -> cycles.Explanation
        self.segments: list = []  # cycles.Segment, in program order
        self.pc = 0
        self.current_block: Block | None = None

    # ------------------------------------------------------------------ diagnostics
    def call_chain(self) -> tuple[CallSite, ...]:
        return tuple(CallSite(f.sub.strip("<>"), f.call_line, f.call_col) for f in reversed(self.frames))

    def report(self, block: Block, error: BlockError) -> None:
        block = error.block or block
        diag = Diagnostic(error.code, block.line, block.column(error.col), error.message, error.hint, self.call_chain())
        key = diag.key()
        if key in self._seen:
            return
        self._seen.add(key)
        if len(self.diagnostics) < MAX_DIAGNOSTICS:
            self.diagnostics.append(diag)
        if len(self.diagnostics) >= MAX_DIAGNOSTICS or error.fatal:
            raise _Stop

    # ------------------------------------------------------------------ running
    def run(self) -> list[Op]:
        structure = analyse(self.program.blocks, self.options.block_delete)
        self.diagnostics.extend(structure.diagnostics)
        if structure.diagnostics:
            return self.ops
        self.links = structure.links
        self.subs = structure.subs
        self.labels = structure.labels
        old_limit = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old_limit, 20_000))  # deep (but bounded) expressions
        try:
            self._loop()
        except _Stop:
            pass
        finally:
            sys.setrecursionlimit(old_limit)
        return self.ops

    def _loop(self) -> None:
        blocks = self.program.blocks
        count = len(blocks)
        block_delete = self.options.block_delete
        words_block = self._words
        weights = self._weights
        ops = self.ops
        pc = 0
        while pc < count:
            block = blocks[pc]
            self.pc = pc
            self.current_block = block
            template = block.template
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
                    self.ops.append(
                        Op(canon.MESSAGE, block.line, message=message.text, block=block, block_col=message.col)
                    )
            body = template.body
            cls = body.__class__
            try:
                if cls is Words:
                    words_block(block, body)
                elif cls is OWord:
                    pc = self._oword(pc, block, body)
                    continue
                elif cls is Assign:
                    self._assign(block, body)
                elif cls is Setup:
                    self._setup(block, body)
            except BlockError as error:
                self.report(block, error)
            pc += 1

    # ------------------------------------------------------------------ blocks
    def _value(self, node, block: Block) -> float:
        return self.evaluator.value(node, block.numbers)

    def _assign(self, block: Block, body: Assign) -> None:
        value = self.evaluator.value(body.value, block.numbers)
        target = body.target
        if target.__class__ is NamedParam:
            self.params.write_named(target.name, value, target.col)
        else:
            index = numbered_index(self.evaluator.value(target.index, block.numbers), target.col)
            self.params.numbered[index] = value

    def _setup(self, block: Block, body: Setup) -> None:
        keyword = body.keyword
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
        setup_statements.apply(self.setup, body, lambda node: self._value(node, block), block.line, self.modal.scale)

    def _emit(self, block: Block, kind: str, col: int, **fields) -> None:
        seq = block.template.seq
        number = None
        if seq is not None:
            value = block.numbers[seq.index] if isinstance(seq, Hole) else seq.value
            number = int(value)
        op = Op(kind, block.line, seq=number, block=block, block_col=col, **fields)
        self.ops.append(op)
        for axis, value in op.axes:
            self.position[axis] = value

    def _words(self, block: Block, body: Words) -> None:
        prep = self._prep.get(id(body))
        if prep is None:
            prep = self._prep[id(body)] = prepare(body)
        if prep.error is not None:
            raise prep.error
        numbers = block.numbers
        value = self.evaluator.value
        gcodes: dict[str, tuple[int, int]] = {}
        mcodes: dict[str, tuple[int, int]] = {}
        for table, words, letter, groups in ((G_GROUPS, prep.g, "G", gcodes), (M_GROUPS, prep.m, "M", mcodes)):
            for node, col in words:
                number = numbers[node.index] if node.__class__ is Hole else value(node, numbers)
                code = int(number)
                group = table.get(code) if code == number else None
                if group is None:
                    raise BlockError(
                        "E403",
                        col,
                        f"{letter}{number:g} is not a code of .rbp",
                        "see the code table in docs/language.md",
                    )
                if group in groups:
                    other = groups[group][0]
                    raise BlockError(
                        "E404",
                        col,
                        f"{letter}{other} and {letter}{code} are both in the {group} group",
                        "one code per modal group in a block",
                    )
                groups[group] = (code, col)
        words: dict[str, tuple[float, int]] = {}
        for letter, node, col in prep.other:
            words[letter] = (numbers[node.index] if node.__class__ is Hole else value(node, numbers), col)
        if prep.simple and not mcodes and "cycle" not in gcodes and "non-modal" not in gcodes:
            self._execute_motion(block, gcodes, words)
        else:
            self._execute(block, gcodes, mcodes, words)

    def _execute_motion(self, block: Block, gcodes: dict, words: dict) -> None:
        """The common block: modal codes, feed and one move of Z X1 X2 U."""
        modal = self.modal
        if gcodes:
            self._units_and_distance(gcodes)
        motion = gcodes.get("motion")
        code = None
        if "Z" in words or "X1" in words or "X2" in words or "U" in words:
            code = motion[0] if motion is not None else modal.motion
            if code is None:
                first = next(a for a in LENGTH_AXES if a in words)
                raise BlockError(
                    "E407", words[first][1], f"{first} with no motion mode in force", "give G0 or G1 in this block"
                )
            if code == 1 and "U" in words:
                raise BlockError("E405", words["U"][1], "U is not used by G1", "move U with G0")
        self._feed_and_motion(words, motion)
        if code is not None:
            self._motion(block, code, motion[1] if motion else 0, words)

    def _units_and_distance(self, gcodes: dict) -> None:
        """G20/G21 and G90/G91 come first: every word of their block is in the new mode."""
        modal = self.modal
        if "units" in gcodes:
            modal.scale = INCH if gcodes["units"][0] == 20 else 1.0
        if "distance" in gcodes:
            modal.incremental = gcodes["distance"][0] == 91

    def _feed_and_motion(self, words: dict, motion) -> None:
        """The modal feed (F) and motion mode (G0/G1) the block leaves in force."""
        modal = self.modal
        if "F" in words:
            feed, col = words["F"]
            if not feed > 0:
                raise BlockError(
                    "E410", col, f"F{feed:g} is not a feed rate", "a feed rate is positive, mm/min (in/min under G20)"
                )
            modal.feed = feed * modal.scale
        if motion is not None:
            modal.motion = motion[0]

    def _execute(self, block: Block, gcodes: dict, mcodes: dict, words: dict) -> None:
        modal = self.modal
        self._units_and_distance(gcodes)
        nonmodal = gcodes.get("non-modal")
        motion = gcodes.get("motion")
        cycle = gcodes.get("cycle")
        clamp = mcodes.get("clamp")
        if cycle is not None and motion is not None:
            raise BlockError(
                "E404",
                cycle[1],
                f"G{motion[0]} and G{cycle[0]} both move the machine",
                "put the cycle in a block of its own",
            )

        # which code uses each word
        owner_p = [
            c
            for c in (
                ("G4", nonmodal) if nonmodal and nonmodal[0] == 4 else None,
                ("M10", clamp) if clamp and clamp[0] == 10 else None,
                ("G70", cycle) if cycle and cycle[0] == 70 else None,
                ("G0", motion) if motion and motion[0] == 0 else None,
            )
            if c is not None
        ]
        if "P" in words and len(owner_p) > 1:
            raise BlockError(
                "E406", words["P"][1], f"P is claimed by both {owner_p[0][0]} and {owner_p[1][0]}", "split the block"
            )
        axis_owner = None  # motion code for the axis words
        has_axes = any(a in words for a in LENGTH_AXES) or ("P" in words and not owner_p)
        if has_axes:
            if motion is not None:
                axis_owner = motion[0]
            else:
                first = next(a for a in AXIS_WORDS if a in words and (a != "P" or not owner_p))
                col = words[first][1]
                if cycle is not None:
                    raise BlockError(
                        "E405", col, f"{first} is not used by G{cycle[0]}", "cycles move the axes themselves"
                    )
                if nonmodal is not None and nonmodal[0] == 28:
                    raise BlockError(
                        "E405", col, f"{first} is not used by G28", "G28 homes the side rolls, lower roll and clamp"
                    )
                if modal.motion is None:
                    raise BlockError(
                        "E407", col, f"{first} with no motion mode in force", "give G0 or G1 in this block"
                    )
                axis_owner = modal.motion
        if owner_p and owner_p[0][0] == "G0":
            owner_p = []  # P is an axis word of this G0
        cycle_code = cycle[0] if cycle is not None else None
        for letter, (_, col) in words.items():
            if letter == "F" or letter in LENGTH_AXES:
                continue
            if letter == "P":
                if owner_p or axis_owner == 0:
                    continue
                if axis_owner == 1:
                    raise BlockError("E405", col, "P is not used by G1", "set the clamp force with M10 P… or G0 P…")
                raise BlockError("E405", col, "P is not used by any code in this block")
            if cycle_code is None or letter not in CYCLE_WORDS[cycle_code]:
                used_by = " or ".join(f"G{c}" for c, ws in CYCLE_WORDS.items() if letter in ws)
                where = f"G{cycle_code}" if cycle_code is not None else "any code in this block"
                raise BlockError("E405", col, f"{letter} is not used by {where}", f"{letter} belongs to {used_by}")
        if axis_owner == 1:
            for axis in ("U", "P"):
                if axis in words:
                    raise BlockError("E405", words[axis][1], f"{axis} is not used by G1", f"move {axis} with G0")

        self._feed_and_motion(words, motion)

        # execute, in LinuxCNC's order: clamp, dwell, home, motion, cycle, stop
        if clamp is not None:
            self._clamp(block, clamp, words)
        if nonmodal is not None:
            if nonmodal[0] == 4:
                if "P" not in words:
                    raise BlockError("E411", nonmodal[1], "G4 needs P, the dwell in seconds")
                seconds, col = words["P"]
                if seconds < 0:
                    raise BlockError("E412", col, f"G4 P{seconds:g}: a dwell cannot be negative")
                longest = self.setup.machine.max_dwell
                if seconds > longest:
                    raise BlockError("E412", col, f"G4 P{seconds:g}: longer than the machine's longest dwell of {longest:g} s",
                                     "split it, or raise max_dwell in the machine profile")
                self._emit(block, canon.DWELL, nonmodal[1], seconds=seconds, origin="G4")
            else:
                machine = self.setup.machine
                self.moved = True
                targets = {"X1": 0.0, "X2": 0.0, "U": machine.open_position, "P": 0.0}
                self._emit(block, canon.HOME, nonmodal[1], axes=canon.ordered(targets), origin="G28")
        if axis_owner is not None:
            self._motion(block, axis_owner, motion[1] if motion else 0, words)
        if cycle is not None:
            self._cycle(block, cycle, words)
        stop = mcodes.get("stop")
        if stop is not None:
            code, col = stop
            if code in (0, 1):
                self._emit(block, canon.STOP, col, optional=code == 1, origin=f"M{code}")
            else:
                self._emit(block, canon.END, col, origin=f"M{code}")
                raise _Stop

    def _clamp(self, block: Block, clamp: tuple[int, int], words: dict) -> None:
        code, col = clamp
        machine = self.setup.machine  # clamping is not motion: setup statements may still follow
        if code == 10:
            force = machine.default_clamp_force
            if "P" in words:
                force, pcol = words["P"]
                if not force > 0:
                    raise BlockError("E412", pcol, f"M10 P{force:g}: a clamp force is positive, kN")
            self._emit(block, canon.CLAMP, col, axes=canon.ordered({"U": 0.0, "P": force}), origin="M10")
        else:
            targets = {"U": machine.open_position, "P": 0.0}
            self._emit(block, canon.UNCLAMP, col, axes=canon.ordered(targets), origin="M11")

    def _motion(self, block: Block, code: int, col: int, words: dict) -> None:
        modal = self.modal
        if code == 1:
            if "Z" not in words:
                raise BlockError(
                    "E408",
                    col or next(iter(words.values()))[1],
                    "G1 needs Z",
                    "a G1 feeds the profile: give its Z target",
                )
            if modal.feed is None:
                raise BlockError(
                    "E409",
                    col or words["Z"][1],
                    "G1 with no feed rate in force",
                    "give F (mm/min) in this block or before it",
                )
        scale = modal.scale
        if modal.incremental:
            axes = tuple(
                (axis, words[axis][0] * (scale if axis != "P" else 1.0) + self._current(axis))
                for axis in AXIS_WORDS
                if axis in words
            )
        elif scale == 1.0:
            axes = tuple((axis, words[axis][0]) for axis in AXIS_WORDS if axis in words)
        else:
            axes = tuple(
                (axis, words[axis][0] * (scale if axis != "P" else 1.0)) for axis in AXIS_WORDS if axis in words
            )
        self.moved = True
        if code == 0:
            self._emit(block, canon.RAPID, col or words[axes[0][0]][1], axes=axes, origin="G0")
        else:
            self._emit(block, canon.FEED, col or words["Z"][1], axes=axes, feed=modal.feed, origin="G1")

    def _current(self, axis: str) -> float:
        if axis not in self.position:  # U starts open: that is the machine's to say
            self.position[axis] = self.setup.machine.open_position
        return self.position[axis]

    def _cycle(self, block: Block, cycle: tuple[int, int], words: dict) -> None:
        from .cycles import check_cycle

        self.moved = True
        check_cycle(self, block, cycle, words)

    def _out_of_work(self, block: Block) -> None:
        """The work budget is spent: an error at the innermost loop (or call) that spent it."""
        loops = self._loops()
        active = [pc for pc in loops if pc <= self.pc]
        where, col = block, getattr(block.template.body, "col", 1)
        what = "the program"
        if active:
            where = self.program.blocks[max(active)]
            col, what = where.template.body.col, f"the loop at line {where.line}"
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

    def _loops(self) -> dict:
        return self.frames[-1].loops if self.frames else self._main_loops

    def _iterate(self, loop_pc: int, col: int, label: str) -> None:
        loops = self._loops()
        count = loops.get(loop_pc, 0) + 1
        if count > self.options.max_iterations:
            opening = self.program.blocks[loop_pc]
            raise BlockError(
                "E308",
                opening.template.body.col,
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
        link = self.links.get(pc)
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
                if self._condition(self.program.blocks[here], self.program.blocks[here].template.body):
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
        target = self.subs.get(label)
        if target is None:
            raise BlockError(
                "E206",
                word.col,
                f"{show(label)} is not defined",
                f"define it with {show(label)} sub … {show(label)} endsub",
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


def interpret(program: Program, options: Options | None = None, base_dir: str = ".") -> Interpreter:
    interpreter = Interpreter(program, options, base_dir)
    interpreter.run()
    return interpreter
