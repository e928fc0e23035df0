"""O-word structure: match every construct's opening and closing words once,
before anything runs, as LinuxCNC does when it reads a file.

The result is a table of jumps by block index, the subroutine table, and the
diagnostics of unbalanced or mislabelled constructs (reported at the opening
word, docs/language.md).  Iterative, so 20 000 unclosed words cost nothing special.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, cast

from rbcnc.lang.ast import Block, Computed, Const, Hole, OWord, Words
from rbcnc.lang.diagnostics import Diagnostic

# keyword -> allowed number of values
ARITY = {
    "sub": (0, 0),
    "endsub": (0, 1),
    "call": (0, 30),
    "if": (1, 1),
    "elseif": (1, 1),
    "else": (0, 0),
    "endif": (0, 0),
    "while": (1, 1),
    "endwhile": (0, 0),
    "do": (0, 0),
    "repeat": (1, 1),
    "endrepeat": (0, 0),
    "break": (0, 0),
    "continue": (0, 0),
    "return": (0, 1),
}
LOOPS = ("while", "do", "repeat")


def label_of(block: Block, word: OWord) -> str | None:
    """``"<frame>"`` for a named label, ``"100"`` for a numbered one; None if bad."""
    label = word.label
    if isinstance(label, str):
        return f"<{label}>" if label else None
    if not isinstance(label, (Hole, Const)):
        return None
    value = block.literal(label)
    if value != int(value):
        return None
    return str(int(value))


def show(label: str) -> str:
    return f"O{label}" if label != COMPUTED else "O[…]"


COMPUTED = "[]"  # the label of a computed call (O[#<n> + 1] call): its number is known when the call runs


def stop_codes(block: Block) -> tuple[int, ...]:
    """The M codes of a block written as numbers (M2, M30, M98, M99): what the structure of a program with
    Fanuc-style subprograms turns on, read before anything runs."""
    body = block.template.body
    if body.__class__ is not Words:
        return ()
    found = []
    for word in body.words:
        if word.letter == "M" and word.value.__class__ in (Hole, Const):
            value = block.literal(word.value)
            if value.is_integer():
                found.append(int(value))
    return tuple(found)


@dataclass(slots=True)
class _Open:
    kind: str
    label: str
    pc: int
    branches: list[int] = field(default_factory=list)  # if: the if, elseifs and else
    has_else: bool = False


class Link(NamedTuple):
    """A construct's jump: its role and up to two block indices (-1: none)."""

    role: str
    a: int = -1
    b: int = -1


@dataclass(slots=True)
class Structure:
    # pc -> (role, targets…): see Interpreter._oword for how each is followed
    links: dict[int, Link] = field(default_factory=dict)
    subs: dict[str, tuple[int, int]] = field(default_factory=dict)  # label -> (sub pc, endsub pc)
    subprograms: dict[str, tuple[int, int]] = field(default_factory=dict)  # Fanuc's O100 … M99: (O pc, M99 pc)
    labels: dict[int, str] = field(default_factory=dict)  # pc -> label
    diagnostics: list[Diagnostic] = field(default_factory=list)


def analyse(blocks: list[Block], block_delete: bool = False, limit: int = 200) -> Structure:
    out = Structure()
    stack: list[_Open] = []
    links = out.links
    diags = out.diagnostics

    def report(pc: int, code: str, message: str, hint: str | None = None, keyword: bool = False) -> None:
        if len(diags) >= limit:
            return
        block = blocks[pc]
        word = cast(OWord, block.template.body)
        col = word.keyword_col if keyword and word.keyword_col else word.col
        diags.append(Diagnostic(code, block.line, block.column(col), message, hint))

    def unclosed(entry: _Open, why: str) -> None:
        closer = {"sub": "endsub", "if": "endif", "while": "endwhile", "do": "while", "repeat": "endrepeat",
                  "subprogram": "M99"}
        if entry.kind == "subprogram":
            report(entry.pc, "E201", f"subprogram {show(entry.label)} is not closed{why}", "end it with M99")
            return
        report(
            entry.pc,
            "E201",
            f"{show(entry.label)} {entry.kind} is not closed{why}",
            f"close it with {show(entry.label)} {closer[entry.kind]}",
        )

    def close(pc: int, kind: str, label: str, keyword: str) -> _Open | None:
        """Pop the construct that ``keyword`` at pc closes, reporting what it skips."""
        if stack and stack[-1].label == label and stack[-1].kind == kind:
            return stack.pop()
        for depth in range(len(stack) - 1, -1, -1):
            if stack[depth].label == label and stack[depth].kind == kind:
                for entry in stack[depth + 1 :]:
                    unclosed(entry, f" before {show(label)} {keyword} at line {blocks[pc].line}")
                del stack[depth + 1 :]
                return stack.pop()
        if stack and stack[-1].label == label:
            entry = stack.pop()
            report(
                entry.pc,
                "E203",
                f"{show(label)} {entry.kind} is closed by {show(label)} {keyword} at line {blocks[pc].line}",
                f"a {entry.kind} is closed by its own closing word",
            )
            return None
        report(pc, "E202", f"{show(label)} {keyword} closes nothing", f"no open {show(label)} {kind} before it", True)
        return None

    main_ended = False  # a top-level M2/M30 was passed: a bare O<number> now opens a Fanuc-style subprogram
    for pc, block in enumerate(blocks):
        template = block.template
        word = template.body
        if template.delete and block_delete:
            continue
        if word.__class__ is Words:
            codes = stop_codes(block)
            if not codes:
                continue
            if 99 in codes:
                if stack and stack[0].kind == "subprogram":  # (a subprogram opens only with nothing open)
                    for inner in stack[1:]:
                        unclosed(inner, f" before M99 at line {block.line}")
                    opened = stack[0]
                    del stack[:]
                    links[opened.pc] = Link("subprogram", pc)
                    links[pc] = Link("M99", opened.pc)
                    out.subprograms.setdefault(opened.label, (opened.pc, pc))
                else:
                    inside = next((item for item in stack if item.kind == "sub"), None)
                    col = next(w.col for w in word.words if w.letter == "M")
                    if len(diags) < limit:
                        diags.append(Diagnostic(
                            "E212", block.line, block.column(col),
                            f"M99 ends a subprogram, and this is inside {show(inside.label)} sub" if inside else
                            "M99 ends a subprogram (O100 … M99 after the main program's M2 or M30); in the main "
                            "program it is an error",
                            f"end {show(inside.label)} with {show(inside.label)} endsub" if inside else
                            "end the main program with M2 or M30"))
            elif (2 in codes or 30 in codes) and not stack:
                main_ended = True
            continue
        if not isinstance(word, OWord):
            continue
        if isinstance(word.label, Computed):
            if word.keyword != "call":
                report(pc, "E210", "only a call may compute its label: O[#<n> + 1] call",
                       "label a construct with a whole number or a <name>")
                continue
            out.labels[pc] = COMPUTED
            links[pc] = Link("call",)
            continue
        label = label_of(block, word)
        if label is None:
            report(pc, "E210", "an O-word label is a whole number or a <name>")
            continue
        out.labels[pc] = label
        keyword = word.keyword
        if keyword is None:
            if main_ended and not stack and not label.startswith("<"):
                if label in out.subprograms:
                    report(pc, "E205", f"subprogram {show(label)} is already defined at line "
                           f"{blocks[out.subprograms[label][0]].line}")
                elif label in out.subs:
                    report(pc, "E205", f"{show(label)} is already defined as a subroutine at line "
                           f"{blocks[out.subs[label][0]].line}")
                stack.append(_Open("subprogram", label, pc))
                continue
            report(
                pc,
                "E209",
                f"{show(label)} has no keyword",
                "a bare O-word titles the program only before any other block, and opens a subprogram "
                "(O100 … M99) only after the main program's M2 or M30" if not label.startswith("<") else
                "a bare O<name> titles the program only before any other block",
            )
            continue
        low, high = ARITY[keyword]
        if not low <= len(word.args) <= high:
            wanted = f"{low}" if low == high else f"{low} or {high}"
            report(pc, "E211", f"{show(label)} {keyword} takes {wanted} value(s), not {len(word.args)}", keyword=True)
            continue
        if keyword == "sub":
            if label in out.subprograms:
                report(pc, "E205", f"{show(label)} is already defined as a subprogram (O… M99) at line "
                       f"{blocks[out.subprograms[label][0]].line}")
            if stack:
                report(
                    pc,
                    "E204",
                    f"{show(label)} sub is inside {show(stack[-1].label)} {stack[-1].kind}",
                    "define subroutines at the top level",
                )
            if label in out.subs:
                report(pc, "E205", f"{show(label)} sub is already defined at line {blocks[out.subs[label][0]].line}")
            stack.append(_Open("sub", label, pc))
        elif keyword == "endsub":
            entry = close(pc, "sub", label, keyword)
            if entry is not None:
                links[entry.pc] = Link("sub", pc)
                links[pc] = Link("endsub",)
                out.subs.setdefault(label, (entry.pc, pc))
        elif keyword == "if":
            stack.append(_Open("if", label, pc, [pc]))
        elif keyword in ("elseif", "else"):
            top = stack[-1] if stack else None
            if top is None or top.kind != "if" or top.label != label:
                report(pc, "E202", f"{show(label)} {keyword} is not inside {show(label)} if", None, True)
                continue
            if top.has_else:
                report(
                    pc, "E203", f"{show(label)} {keyword} follows {show(label)} else", "else is the last branch", True
                )
                continue
            top.has_else = keyword == "else"
            top.branches.append(pc)
        elif keyword == "endif":
            entry = close(pc, "if", label, keyword)
            if entry is not None:
                branches = entry.branches + [pc]
                for here, following in zip(branches, branches[1:]):
                    links[here] = Link(cast(OWord, blocks[here].template.body).keyword or "", following, pc)
                links[pc] = Link("endif",)
        elif keyword == "do":
            stack.append(_Open("do", label, pc))
        elif keyword == "while":
            top = stack[-1] if stack else None
            if top is not None and top.kind == "do" and top.label == label:
                stack.pop()
                links[top.pc] = Link("do", pc)
                links[pc] = Link("do-while", top.pc)
            else:
                stack.append(_Open("while", label, pc))
        elif keyword == "endwhile":
            entry = close(pc, "while", label, keyword)
            if entry is not None:
                links[entry.pc] = Link("while", pc)
                links[pc] = Link("endwhile", entry.pc)
        elif keyword == "repeat":
            stack.append(_Open("repeat", label, pc))
        elif keyword == "endrepeat":
            entry = close(pc, "repeat", label, keyword)
            if entry is not None:
                links[entry.pc] = Link("repeat", pc)
                links[pc] = Link("endrepeat", entry.pc)
        elif keyword in ("break", "continue"):
            loop = None
            for entry in reversed(stack):
                if entry.kind == "sub":
                    break
                if entry.kind in LOOPS and entry.label == label:
                    loop = entry
                    break
            if loop is None:
                report(
                    pc,
                    "E207",
                    f"{show(label)} {keyword} is not inside loop {show(label)}",
                    "break and continue name the loop they leave",
                    True,
                )
                continue
            links[pc] = Link(keyword, loop.pc)  # the loop's own links are complete by run time
        elif keyword == "return":
            if not any(entry.kind == "sub" for entry in stack):
                report(pc, "E208", f"{show(label)} return is outside any subroutine", None, True)
                continue
            links[pc] = Link("return",)
        elif keyword == "call":
            links[pc] = Link("call",)
    for entry in stack:
        unclosed(entry, " by the end of the program")
    return out
