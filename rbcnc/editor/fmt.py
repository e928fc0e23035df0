"""``rbcnc fmt``: one canonical layout for .rbp programs.

Each block is written again from its parse: codes, word letters, setup
keywords, fields, operators and function names in upper case (O-word
keywords in lower case, as the language reference writes them); one space
between words; the words of a block in execution order (N first, then the G
and M codes in the order the block runs them, then the axis words and the
others); numbers as written (blanks inside them dropped); expressions with one
space around binary operators and only the brackets they need; named
parameters and O-word names as first written; O-word bodies indented by two
spaces; trailing comments aligned within a run of lines.  A line that does not
parse, or whose comment stands between its words, is kept as it is.  The
result compiles to exactly the same canon (a test over every program in the
repository, the golden corpus and generated programs); ``fmt`` is idempotent.
"""

from __future__ import annotations

import re
from typing import Any

from rbcnc.interp.codes import G_CODES, M_CODES
from rbcnc.lang.ast import (
    Assign,
    Binary,
    Block,
    Call,
    Computed,
    Const,
    Field,
    Hole,
    Name,
    NamedParam,
    NumParam,
    OWord,
    Setup,
    Str,
    Template,
    Unary,
    Words,
)
from rbcnc.lang.parser import MAX_LINE, Parser, decode
from rbcnc.lang.shape import shape_of

INDENT = "  "
OPENERS = ("sub", "if", "while", "do", "repeat")
CLOSERS = ("endsub", "endif", "endwhile", "endrepeat")
MIDDLES = ("else", "elseif")
WORD_ORDER = ("Z", "X1", "X2", "U", "P", "E", "R", "K", "C", "H", "Q", "L", "A", "F")
PRECEDENCE = {"**": 4, "*": 3, "/": 3, "MOD": 3, "+": 2, "-": 2, "EQ": 1, "NE": 1, "GT": 1, "GE": 1, "LT": 1,
              "LE": 1, "AND": 0, "OR": 0, "XOR": 0}
_COMMENT = re.compile(r'\([^)]*\)|;.*$|"(?:[^"\\]|\\.)*"')
_NAME = re.compile(r"<([^>\n]*)>")


class _Context:
    def __init__(self, names: dict[str, str]) -> None:
        self.names = names  # normalised name -> as first written

    def name(self, normal: str) -> str:
        return self.names.get(normal, normal)


def _first_names(lines: list[str]) -> dict[str, str]:
    names: dict[str, str] = {}
    for line in lines:
        code = _COMMENT.sub(lambda m: m.group(0) if m.group(0).startswith('"') else "", line)
        for match in _NAME.finditer(code):
            raw = match.group(1)
            names.setdefault("".join(raw.split()).lower(), raw.strip())
    return names


def _number(text: str) -> str:
    return "".join(text.split())


def _expr(node: Any, block: Block, numbers: tuple[str, ...], ctx: _Context, parent: int = 9, right: bool = False) -> str:
    if isinstance(node, Hole):
        return _number(numbers[node.slot])
    if isinstance(node, Const):
        return f"{node.value:g}" if node.value == int(node.value) else repr(node.value)
    if isinstance(node, NumParam):
        inner = node.number
        if isinstance(inner, (Hole, Const, NumParam, NamedParam)):
            return "#" + _expr(inner, block, numbers, ctx)
        return "#[" + _expr(inner, block, numbers, ctx) + "]"
    if isinstance(node, NamedParam):
        return f"#<{ctx.name(node.name)}>"
    if isinstance(node, Unary):
        return node.op + _expr(node.operand, block, numbers, ctx, 5)  # a binary operand comes bracketed
    if isinstance(node, Call):
        if node.func == "ATAN" and len(node.args) == 2:
            return f"ATAN[{_expr(node.args[0], block, numbers, ctx)}]/[{_expr(node.args[1], block, numbers, ctx)}]"
        return f"{node.func}[{_expr(node.args[0], block, numbers, ctx)}]"
    if isinstance(node, Binary):
        level = PRECEDENCE[node.op]
        text = (f"{_expr(node.left, block, numbers, ctx, level)} {node.op} "
                f"{_expr(node.right, block, numbers, ctx, level, right=True)}")
        if level < parent or (right and level == parent):
            return f"[{text}]"
        return text
    raise TypeError(f"not an expression: {node!r}")


def _value(node: Any, block: Block, numbers: tuple[str, ...], ctx: _Context) -> str:
    """A word's value: a number or parameter as it is, anything else in brackets."""
    text = _expr(node, block, numbers, ctx)
    if isinstance(node, (Binary,)) and not text.startswith("["):
        return f"[{text}]"
    return text


def _word_key(letter: str, value: str) -> tuple[int, float]:
    if letter in ("G", "M"):
        try:
            number = int(float(value))
        except ValueError:
            return (50, 0)  # a computed code: after the literal ones, in written order
        code = (G_CODES if letter == "G" else M_CODES).get(number)
        return (code.order if code is not None else 40, 0 if letter == "G" else 0.5)
    return (100 + (WORD_ORDER.index(letter) if letter in WORD_ORDER else 50), 0)


def _words(body: Words, block: Block, numbers: tuple[str, ...], ctx: _Context) -> str:
    items = []
    for index, word in enumerate(body.words):
        value = _value(word.value, block, numbers, ctx)
        letter = word.letter.upper()
        text = f"{letter}={value}" if len(letter) > 1 else f"{letter}{value}"
        items.append((_word_key(letter, value), index, text))
    return " ".join(text for _, _, text in sorted(items))


def _setup(body: Setup, block: Block, numbers: tuple[str, ...], ctx: _Context) -> str:
    parts = [body.keyword]
    head = body.head
    if isinstance(head, Str):
        parts.append('"' + head.text.replace("\\", "\\\\").replace('"', '\\"') + '"')
    elif isinstance(head, Name):
        parts.append(head.text)
    for item in body.items:
        if isinstance(item, Field):
            parts.append(f"{item.name}={_value(item.value, block, numbers, ctx)}")
        else:
            parts.append(_value(item, block, numbers, ctx))
    return " ".join(parts)


def _oword(body: OWord, block: Block, numbers: tuple[str, ...], ctx: _Context) -> str:
    label = body.label
    if isinstance(label, Computed):  # O[#<n> + 1] call, O#<n> call
        inner = _expr(label.expr, block, numbers, ctx)
        shown = "O" + (inner if isinstance(label.expr, (NumParam, NamedParam)) or inner.startswith("[") else f"[{inner}]")
    else:
        shown = f"O<{ctx.name(label)}>" if isinstance(label, str) else "O" + _expr(label, block, numbers, ctx)
    parts = [shown] + ([body.keyword] if body.keyword else [])
    for arg in body.args:
        text = _expr(arg, block, numbers, ctx)
        parts.append(text if text.startswith("[") else f"[{text}]")
    return " ".join(parts)


def _split_comments(line: str) -> tuple[str, str, str] | None:
    """(leading comments, code, trailing comments) of a line; None when a comment stands between words."""
    spans = [(m.start(), m.end()) for m in _COMMENT.finditer(line) if not m.group(0).startswith('"')]
    if not spans:
        return "", line.strip(), ""
    outside = bytearray(b"\1") * len(line)  # 1: not inside a comment (one pass over the spans: linear in the line)
    for a, b in spans:
        outside[a:b] = bytes(b - a)
    code_chars = [i for i, ch in enumerate(line) if outside[i] and not ch.isspace()]
    if not code_chars:
        return " ".join(line[a:b] for a, b in spans), "", ""
    first, last = code_chars[0], code_chars[-1]
    leading = [line[a:b] for a, b in spans if b <= first]
    trailing = [line[a:b] for a, b in spans if a > last]
    if len(leading) + len(trailing) != len(spans):
        return None
    return " ".join(leading), line[first:last + 1], " ".join(trailing)


def format_text(text: str) -> str:
    """The canonical layout of a program's text (lines that cannot be formatted are kept)."""
    lines = text.split("\n")
    ends_with_newline = text.endswith("\n")
    if ends_with_newline:
        lines = lines[:-1]
    ctx = _Context(_first_names(lines))
    parser = Parser()
    out: list[tuple[str, str, str] | str] = []  # (indent + code, trailing comment) or a kept line
    depth = 0
    closed = False
    for number, raw in enumerate(lines, 1):
        line = raw[:-1] if raw.endswith("\r") else raw
        if closed or line.strip() in ("%", ""):
            out.append(line.strip() if not closed else line)
            closed = closed or (line.strip() == "%" and any(isinstance(o, tuple) for o in out))
            continue
        if len(line) > MAX_LINE:  # the checker refuses it (E104); formatting it would cost without bound
            out.append(line)
            continue
        split = _split_comments(line)
        block = parser.block(number, line)
        if split is None or not isinstance(block, Block):
            out.append(line.rstrip())
            continue
        leading, _, trailing = split
        template: Template = block.template
        numbers = shape_of(line).numbers
        body = template.body
        code = _body(body, block, numbers, ctx)
        if body is not None and isinstance(body, OWord) and body.keyword in CLOSERS + MIDDLES:
            depth = max(depth - 1, 0)
        prefix = ("/" if template.delete else "")
        if template.seq is not None:
            prefix += "N" + _expr(template.seq, block, numbers, ctx) + (" " if code else "")
        text = prefix + code
        if leading:
            text = (leading + " " + text).strip()
        out.append((INDENT * depth + text if text else "", trailing, ""))
        if body is not None and isinstance(body, OWord) and body.keyword in OPENERS + MIDDLES:
            depth += 1
    return _align(out) + ("\n" if ends_with_newline else "")


def _body(body: Any, block: Block, numbers: tuple[str, ...], ctx: _Context) -> str:
    if body is None:
        return ""
    if isinstance(body, Words):
        return _words(body, block, numbers, ctx)
    if isinstance(body, Assign):
        return f"{_expr(body.target, block, numbers, ctx)} = {_value(body.value, block, numbers, ctx)}"
    if isinstance(body, Setup):
        return _setup(body, block, numbers, ctx)
    if isinstance(body, OWord):
        return _oword(body, block, numbers, ctx)
    raise TypeError(f"not a block body: {body!r}")


def _align(out: list[tuple[str, str, str] | str]) -> str:
    """Trailing comments aligned within a run of lines that have them."""
    lines: list[str] = []
    run: list[tuple[str, str]] = []

    def flush() -> None:
        if run:
            width = max(len(code) for code, _ in run)
            lines.extend(f"{code.ljust(width)}  {comment}" if code else comment for code, comment in run)
            run.clear()

    for item in out:
        if isinstance(item, tuple) and item[1]:
            run.append((item[0], item[1]))
            continue
        flush()
        lines.append(item[0] if isinstance(item, tuple) else item)
    flush()
    return "\n".join(lines)


def too_long(text: str) -> tuple[int, int] | None:
    """The first line longer than the checker's limit, (line number, its length); None when there is none."""
    for number, line in enumerate(text.split("\n"), 1):
        if len(line) > MAX_LINE:
            return number, len(line)
    return None


def format_file(data: bytes) -> str | None:
    """The formatted text of a file, None when it is not UTF-8 text (left alone)."""
    text, problem = decode(data)
    if problem is not None:
        return None
    return format_text(text)
