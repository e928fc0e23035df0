"""Parsing: program text -> :class:`Program` (blocks and syntax diagnostics).

Each line is one block.  A line is shaped (its numbers lifted out, see
``rbcnc.lang.shape``) and the shape is parsed once by the lark grammar; lines of
the same shape share the :class:`~rbcnc.lang.ast.Template`.  The exact parser,
from the same grammar with no holes, parses the rare line that cannot be shaped
and is the reference that the shape cache is tested against.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, cast

from .ast import (
    Assign,
    Binary,
    Block,
    Call,
    Computed,
    Const,
    Field,
    Hole,
    Message,
    Name,
    NamedParam,
    NumParam,
    OWord,
    Setup,
    Str,
    Template,
    Unary,
    Word,
    Words,
)
from .diagnostics import Diagnostic
from .shape import HOLE, MESSAGE_KINDS, Shape, fast_shape, fast_shapes, shape_of

MAX_LINE = 4096  # characters; LinuxCNC allows 256
MAX_NESTING = 64  # bracket depth
MAX_DIAGNOSTICS = 200  # per file; past this the file is reported as too broken

_PERCENT = re.compile(r"[ \t]*%[ \t\r]*\Z")
_NUMBER_RE = re.compile(r"[0-9]+\.?[0-9]*|\.[0-9]+")


def _name(text: str) -> str:
    """Normalise a <name>: blanks are insignificant, case is folded."""
    return "".join(text[1:-1].split()).lower()


class _Builder:
    """Inline LALR callbacks that build AST nodes (faster than a lark Tree)."""

    def __init__(self) -> None:
        self.text = ""  # the shape being parsed (for hole indices)

    def start(self, c: list[Any]) -> Any:
        delete, seq, body = c
        if seq is None:
            return Template(body, delete is not None)
        return Template(body, delete is not None, seq[0], seq[1])

    def block_delete(self, c: list[Any]) -> Any:
        return True

    def seqnum(self, c: list[Any]) -> Any:
        return (c[1], c[0].column)

    def words(self, c: list[Any]) -> Any:
        return Words(tuple(c))

    def word(self, c: list[Any]) -> Any:
        return Word(c[0].value.upper(), c[1], c[0].column)

    def ext_word(self, c: list[Any]) -> Any:
        name = "".join(c[0].value[:-1].split()).upper()
        return Word(name, c[1], c[0].column)

    def assignment(self, c: list[Any]) -> Any:
        return Assign(c[0], c[2], c[1].column)

    def setup(self, c: list[Any]) -> Any:
        return Setup(c[0].value.upper(), c[1], tuple(c[2:]), c[0].column)

    def setup_string(self, c: list[Any]) -> Any:
        raw = c[0].value[1:-1]
        return Str(re.sub(r"\\(.)", r"\1", raw), c[0].column)

    def setup_name(self, c: list[Any]) -> Any:
        return Name(c[0].value.upper(), c[0].column)

    def setup_field(self, c: list[Any]) -> Any:
        return Field("".join(c[0].value[:-1].split()).upper(), c[1], c[0].column)

    def oword(self, c: list[Any]) -> Any:
        keyword = c[2]
        args = tuple(a for a in c[3:] if a is not None)
        if keyword is None:
            return OWord(c[1], None, args, c[0].column, 0)
        return OWord(c[1], keyword.value.lower(), args, c[0].column, keyword.column)

    def olabel_expr(self, c: list[Any]) -> Any:
        return Computed(c[0])

    def olabel(self, c: list[Any]) -> Any:
        item = c[0]
        if hasattr(item, "type"):  # ANGLE_NAME token
            return _name(item.value)
        return item

    def number(self, c: list[Any]) -> Any:
        token = c[0]
        if token.value == HOLE:
            return Hole(self.text.count(HOLE, 0, token.start_pos), token.column)
        value = _float(token.value)
        if value == _INF:  # a line parsed exactly (it holds a HOLE of its own): no number was lifted to check
            raise _TooLarge(token.column)
        return Const(value, token.column)

    def num_param(self, c: list[Any]) -> Any:
        return NumParam(c[1], c[0].column)

    def num_param_call(self, c: list[Any]) -> Any:  # #SIN[90]: the parameter a function's value numbers
        return NumParam(Call(c[1].value.upper(), (c[2],), c[1].column), c[0].column)

    def num_param_atan(self, c: list[Any]) -> Any:  # #ATAN[1]/[1]
        return NumParam(Call("ATAN", (c[2], c[4]), c[1].column), c[0].column)

    def named_param(self, c: list[Any]) -> Any:
        return NamedParam(_name(c[1].value), c[0].column)

    def neg(self, c: list[Any]) -> Any:
        return Unary("-", c[1], c[0].column)

    def pos(self, c: list[Any]) -> Any:
        return Unary("+", c[1], c[0].column)

    def call(self, c: list[Any]) -> Any:
        return Call(c[0].value.upper(), (c[1],), c[0].column)

    def atan(self, c: list[Any]) -> Any:
        return Call("ATAN", (c[1], c[3]), c[0].column)

    def binop(self, c: list[Any]) -> Any:
        op = c[1]
        return Binary(op.value.upper(), c[0], c[2], op.column)


_INF = float("inf")
TOO_LARGE = "this number is too large to represent (beyond about 1.8e308)"
TOO_LARGE_HINT = "check the number: it has too many digits"


def _float(text: str) -> float:
    """A number token's value; blanks inside it are insignificant (docs/language.md)."""
    try:
        return float(text)
    except ValueError:
        return float("".join(text.split()))


def _floats(texts: Iterable[str]) -> tuple[float, ...]:
    try:
        return tuple(map(float, texts))
    except ValueError:  # a number written with blanks inside it
        return tuple(map(_float, texts))


@lru_cache(maxsize=2)
def _parser(shaped: bool) -> tuple[Any, _Builder, threading.Lock]:
    """The LALR parser (from the tables shipped in the package); ``shaped`` lets NUMBER also match a hole.
    Its builder holds the shape being parsed, so one thread parses with it at a time (the lock)."""
    from . import tables

    builder = _Builder()
    return tables.load(shaped, builder), builder, threading.Lock()


@dataclass(slots=True)
class SyntaxProblem:
    """A syntax error in a shape, kept so that lines of one broken shape are cheap."""

    code: str
    col: int  # shape column
    message: str
    hint: str | None = None


_HUMAN = {
    "LETTER": "a word letter",
    "EXT_NAME": "X1= or X2=",
    "NUMBER": "a number",
    "HASH": "a parameter (#)",
    "LSQB": "[",
    "RSQB": "]",
    "MINUS": "-",
    "PLUS": "+",
    "FUNCNAME": "a function",
    "ATAN": "ATAN",
    "OKW": "an O-word keyword (sub, call, if, while, …)",
    "SETUP_KW": "a setup statement",
    "OWORD": "an O-word",
    "FIELD": "a field (NAME=value)",
    "STRING": 'a "string"',
    "NAME": "a name",
    "ANGLE_NAME": "a <name>",
    "EQUALS": "=",
    "SLASH": "/",
    "STAR": "*",
    "POW": "**",
    "MOD": "MOD",
    "CMPOP": "a comparison (EQ NE GT GE LT LE)",
    "LOGOP": "AND, OR or XOR",
    "SEQ": "N",
    "$END": "the end of the line",
}


def _expected(names: Iterable[str]) -> str:
    human = sorted({_HUMAN.get(n, n) for n in names})
    if len(human) > 6:
        human = human[:6] + ["…"]
    return ", ".join(human)


SETUP_KEYWORDS = ("MACHINE", "MATERIAL", "SECTION", "STOCK", "CURVE", "TOLERANCE", "RADIUS")
O_KEYWORDS = ("sub", "endsub", "call", "return", "if", "elseif", "else", "endif", "while", "endwhile", "do",
              "repeat", "endrepeat", "break", "continue")
_LEADING_NAME = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*\$[ \t]*)?([A-Za-z_]{3,})")
_OWORD_KEYWORD = re.compile(r"[ \t]*(?:/[ \t]*)?(?:N[ \t]*\$[ \t]*)?O[ \t]*(?:<[^>]*>|\$)[ \t]*([A-Za-z_]+)", re.I)


def _explain(problem: SyntaxProblem, text: str) -> SyntaxProblem:
    """Say what a person most likely meant, where a syntax error has a usual cause."""
    from rbcnc.text.suggest import did_you_mean

    if problem.code != "E110":
        return problem
    col = problem.col
    char = text[col - 1] if 0 < col <= len(text) else ""
    before = text[: col - 1].rstrip(" \t")
    after_number = bool(before) and (before[-1].isdigit() or before[-1] in ".$")
    if char == "," and after_number:
        return SyntaxProblem("E112", col, "a decimal comma: .rbp numbers take a decimal point",
                             "write 2.5, not 2,5")
    if char in "oO" and after_number and before == text[: col - 1]:
        return SyntaxProblem("E112", col, "the letter O inside a number", "write the digit zero: G70, not G7O")
    keyword = _OWORD_KEYWORD.match(text)
    if keyword and keyword.group(1).lower() not in O_KEYWORDS:
        guess = did_you_mean(keyword.group(1).lower(), O_KEYWORDS)
        if guess:
            return SyntaxProblem("E110", keyword.start(1) + 1, f"'{keyword.group(1)}' is not an O-word keyword",
                                 f"{guess} The keywords are {', '.join(O_KEYWORDS)}")
    leading = _LEADING_NAME.match(text)
    if leading and leading.group(1).upper() not in SETUP_KEYWORDS:
        guess = did_you_mean(leading.group(1), SETUP_KEYWORDS, cutoff=0.75)
        if guess:
            return SyntaxProblem("E110", leading.start(1) + 1, f"'{leading.group(1)}' is not a setup statement",
                                 f"{guess} The setup statements are {', '.join(SETUP_KEYWORDS)}")
    return problem


def _problem(exc: Exception, text: str) -> SyntaxProblem:
    return _explain(_grammar_problem(exc, text), text)


def _grammar_problem(exc: Exception, text: str) -> SyntaxProblem:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

    if isinstance(exc, UnexpectedCharacters):
        col = exc.column
        char = text[col - 1] if col - 1 < len(text) else ""
        if char == "(":
            return SyntaxProblem("E111", col, "comment is not closed", "close it with ')' on this line")
        if char == '"':
            if re.match(r'"(?:[^"\\\n]|\\.)*"', text[col - 1 :]):
                return SyntaxProblem("E110", col, "a string may escape only \\\" and \\\\", "write other characters as they are")
            return SyntaxProblem("E113", col, "string is not closed", "close it with '\"' on this line")
        return SyntaxProblem("E110", col, f"unexpected '{{token}}'; expected {_expected(exc.allowed or ())}")
    if isinstance(exc, UnexpectedToken):
        token = exc.token
        if token.type == "$END":
            return SyntaxProblem(
                "E110", len(text.rstrip()) + 1, f"line ends too early; expected {_expected(exc.expected)}"
            )
        col = token.column
        if token.type == "FIELD" and "EXT_NAME" in exc.expected:
            name = "".join(token.value[:-1].split()).upper()
            return SyntaxProblem("E413", col, f"{name}= is not an extended address", "the extended addresses are X1= and X2=")
        prev = text[: col - 1].rstrip()
        if token.type == "NUMBER" and prev and (prev[-1].isdigit() or prev[-1] in ".$"):
            return SyntaxProblem("E112", col, "malformed number", "a number has at most one '.'")
        return SyntaxProblem("E110", col, f"unexpected '{{token}}'; expected {_expected(exc.expected)}")
    if isinstance(exc, UnexpectedEOF):
        return SyntaxProblem("E110", len(text) + 1, "line ends too early")
    return SyntaxProblem("E110", 1, str(exc).splitlines()[0])


def parse_shape(text: str, shaped: bool = True) -> Template | SyntaxProblem:
    """Parse one shape (or, with ``shaped=False``, one line exactly)."""
    from lark.exceptions import UnexpectedInput

    if text.count("[") > MAX_NESTING:
        problem = _nesting_problem(text)
        if problem is not None:
            return problem
    parser, builder, lock = _parser(shaped)
    with lock:  # the console and the language server compile in threads
        builder.text = text
        try:
            return cast("Template | SyntaxProblem", parser.parse(text))
        except UnexpectedInput as exc:
            return _problem(exc, text)
        except _TooLarge as exc:
            return SyntaxProblem("E306", exc.col, TOO_LARGE, TOO_LARGE_HINT)


class _TooLarge(Exception):
    def __init__(self, col: int) -> None:
        super().__init__(col)
        self.col = col


def _nesting_problem(text: str) -> SyntaxProblem | None:
    depth = 0
    for col, char in enumerate(text, 1):
        if char == "[":
            depth += 1
            if depth > MAX_NESTING:
                return SyntaxProblem(
                    "E105",
                    col,
                    f"brackets nested more than {MAX_NESTING} deep",
                    "split the expression with parameter assignments",
                )
        elif char == "]":
            depth -= 1
    return None


@dataclass(slots=True)
class Program:
    """A parsed program: its blocks in order, and what was wrong with its text."""

    path: str
    lines: list[str]
    blocks: list[Block] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    name: str | None = None  # from a leading O<number> block
    truncated: bool = False  # too many diagnostics, or the work budget spent; the rest of the file was not read
    work: int = 0  # what parsing spent of the run's work budget (new line shapes parsed by the grammar)
    shapes: dict[str, Any] | None = field(default=None, repr=False, compare=False)  # the shape cache it was read with

    @property
    def has_errors(self) -> bool:
        return any(d.is_error for d in self.diagnostics)


SHAPED_PIECE = 1 << 18  # characters of text shaped in one pass of the regex engine (a few MB of numbers at most)
PARSE_WORK = 8  # work units per character of a line shape the grammar parses (a cached shape costs nothing)


class Parser:
    """Parses programs, sharing the shape cache across files.

    A shape the cache does not hold goes to the grammar: about 0.4 ms a line,
    two hundred times a cached one.  A program whose lines all differ in shape
    spends that on every line, so parsing is charged to the run's work budget
    (``PARSE_WORK`` a character of each new shape, roughly what the same time
    buys the interpreter), and a program that spends it all is E310 at the line
    it reached, like a loop that does."""

    def __init__(self) -> None:
        self.cache: dict[str, Template | SyntaxProblem] = {}
        self._spent = threading.local()  # work of the parse under way in this thread

    def template(self, shape: Shape) -> Template | SyntaxProblem:
        found = self.cache.get(shape.text)
        if found is None:
            self._spent.units = getattr(self._spent, "units", 0) + PARSE_WORK * len(shape.text)
            found = self._parse(shape)
            if not shape.exact:
                self.cache[shape.text] = found
        return found

    def _parse(self, shape: Shape) -> Template | SyntaxProblem:
        return parse_shape(shape.text, shaped=not shape.exact)

    def block(self, line_no: int, line: str) -> Block | Diagnostic:
        """One line -> a Block, or the Diagnostic that says why it is not one."""
        fast = fast_shape(line)
        if fast is not None:
            found = self.cache.get(fast[0])
            if found.__class__ is Template:
                numbers = _floats(fast[1])
                if _INF not in numbers:
                    return Block(line_no, found, numbers, line)
        shape = shape_of(line)
        numbers = _floats(shape.numbers)
        if _INF in numbers:  # a literal beyond a double's range
            where = Block(line_no, Template(None), numbers, line).column(shape.offsets[numbers.index(_INF)][0])
            return Diagnostic("E306", line_no, where, TOO_LARGE, TOO_LARGE_HINT)
        found = self.template(shape)
        if isinstance(found, SyntaxProblem):
            from .slips import find

            slip = find(line)  # a person's slip on the line as written: said with the line corrected
            if slip is not None:
                return Diagnostic(slip.code, line_no, slip.col, slip.message, slip.hint)
            col = Block(line_no, Template(None), numbers, line).column(found.col)
            message = found.message
            if "{token}" in message:
                message = message.replace("{token}", _token_text(line, col))
            return Diagnostic(found.code, line_no, col, message, found.hint)
        messages = tuple(Message(text, col, kind) for text, col, kind in shape.messages) if shape.messages else ()
        return Block(line_no, found, numbers, line, messages)

    def parse(self, data: bytes | str, path: str = "<string>", budget: int | None = None,
              previous: Program | None = None) -> Program:
        """``budget``: the work parsing may spend (None: no bound); ``Program.work`` is what it did.

        ``previous``: an earlier version of the text, read by this parser (the language server's, as you
        type).  A line it held as a block is taken from it as it stands, line number aside: its shape is in
        the cache, so it reads as it did and spends no work, and only the lines that changed are shaped.
        Lines with no code (their block may have become the program's name) and lines holding a HOLE of
        their own (never cached) are read again."""
        self._spent.units = 0
        text, problem = decode(data)
        if problem is not None:
            return Program(path, [], diagnostics=[problem])
        lines = text.split("\n")
        program = Program(path, lines, shapes=self.cache)
        known: dict[str, Block] | None = None
        if previous is not None and previous.shapes is self.cache:
            known = {block.source: block for block in previous.blocks
                     if block.template.body is not None and HOLE not in block.source}
        if not text.strip():
            program.diagnostics.append(Diagnostic("E103", 1, 1, "the program is empty", "write at least one block"))
            return program
        add = program.diagnostics.append
        blocks = program.blocks
        errors = 0
        started = False  # a leading % seen
        first_code = True
        seen_seq: dict[float, int] = {}
        block_of = self.block
        cache = self.cache
        # The text is shaped a piece at a time (SHAPED_PIECE characters), as the loop reaches it: a file that
        # stops being read (too many errors, the work budget spent) is never shaped whole, and the numbers
        # held at once are bounded.
        shaped: tuple[list[str], tuple[float, ...]] | None = None
        shapes: list[str] = []
        values: tuple[float, ...] = ()
        piece_first = piece_next = at = taken = 0
        specials = percents = returns = True
        for index, line in enumerate(lines):
            if index == piece_next:
                end = text.find("\n", at + SHAPED_PIECE)
                piece = text[at:] if end < 0 else text[at:end]
                at = len(text) if end < 0 else end + 1
                shaped = _shaped(piece) if known is None else None  # (known lines need no shaping)
                if shaped is not None:
                    shapes, values = shaped
                piece_first, piece_next, taken = index, index + piece.count("\n") + 1, 0
                # what no line of the piece holds need not be looked for in each (a scan of the piece is a
                # memchr; a set's isdisjoint over each line was a twentieth of the parse)
                specials = "(" in piece or ";" in piece or '"' in piece or "<" in piece
                percents = "%" in piece
                returns = "\r" in piece
            if returns and line.endswith("\r"):
                line = line[:-1]
            line_no = index + 1
            found: Block | Diagnostic | None = None
            fast: Block | None = None
            if shaped is not None:  # the plain line whose shape is cached: the hot path, in the text's own pass
                shape = shapes[index - piece_first]
                first = taken
                taken += shape.count(HOLE)
                if len(line) <= MAX_LINE and not (percents and "%" in line):
                    if not specials or ("(" not in line and ";" not in line and '"' not in line and "<" not in line):
                        cached = cache.get(shape[:-1] if returns and shape.endswith("\r") else shape)
                        if cached.__class__ is Template:
                            fast = Block(line_no, cached, values[first:taken], line)
                    elif line[-1] == ")" and _comment_at_end(line):  # a closed comment ends it: "()" in its shape
                        code = shape[:shape.index("(")]
                        cached = cache.get(code + "()")
                        if cached.__class__ is Template:
                            fast = Block(line_no, cached, values[first:first + code.count(HOLE)], line)
            elif known is not None and len(line) <= MAX_LINE:
                old = known.get(line)
                if old is not None:
                    fast = Block(line_no, old.template, old.numbers, line, old.messages)
            if fast is not None:  # what the end of the loop does with a block, less what cannot apply: a cached
                # shape spends no work and makes no error, and a block with a message has code (known's)
                if fast.template.body is not None:
                    first_code = False
                if fast.template.seq is not None:
                    self._sequence(fast, seen_seq, add)
                blocks.append(fast)
                continue
            if "%" in line and _PERCENT.match(line):
                if not started and first_code:
                    started = True
                    first_code = False
                    continue
                break  # the closing %: the rest of the file is ignored
            elif len(line) > MAX_LINE:
                nesting = _nesting_problem(line) if line.count("[") > MAX_NESTING else None
                if nesting is not None:
                    add(Diagnostic(nesting.code, line_no, nesting.col, nesting.message, nesting.hint))
                else:
                    add(
                        Diagnostic(
                            "E104",
                            line_no,
                            MAX_LINE + 1,
                            f"line is {len(line)} characters long; the limit is {MAX_LINE}",
                            "break it into several blocks",
                        )
                    )
                errors += 1
            else:
                found = block_of(line_no, line)
            if isinstance(found, Diagnostic):
                add(found)
                errors += 1
            elif found is not None:
                template = found.template
                if template.body is not None or found.messages:
                    first_code = False
                if template.seq is not None:
                    self._sequence(found, seen_seq, add)
                blocks.append(found)
            if budget is not None and self._spent.units > budget:
                add(_over_budget(budget, line_no))
                program.truncated = True
                break
            if errors >= MAX_DIAGNOSTICS:
                add(
                    Diagnostic(
                        "E120",
                        line_no,
                        1,
                        f"{errors} syntax errors; stopped reading at line {line_no}",
                        "is this an .rbp part program?",
                    )
                )
                program.truncated = True
                break
        self._program_name(program)
        program.work = self._spent.units
        return program

    @staticmethod
    def _sequence(block: Block, seen: dict[float, int], add: Callable[[Diagnostic], None]) -> None:
        template = block.template
        seq = template.seq
        if seq is None:
            return
        value = block.literal(seq)
        if value != int(value):
            add(Diagnostic("E414", block.line, block.column(template.seq_col), "N needs a whole number"))
            return
        first = seen.setdefault(value, block.line)
        if first != block.line:
            add(
                Diagnostic(
                    "W101",
                    block.line,
                    block.column(template.seq_col),
                    f"N{int(value)} was already used at line {first}",
                    "sequence numbers label messages; keep them unique to keep messages clear",
                )
            )

    @staticmethod
    def _program_name(program: Program) -> None:
        """A bare ``O1001`` or ``O<frame>`` before any other block titles the program (LinuxCNC's habit: the
        title may follow subroutine definitions, which run only when called)."""
        blocks = program.blocks
        index = 0
        while index < len(blocks):
            block = blocks[index]
            body = block.template.body
            if body is None:
                index += 1
                continue
            if not isinstance(body, OWord):
                return
            if body.keyword == "sub":  # a definition: the title may follow it
                label = body.label
                for end in range(index + 1, len(blocks)):
                    other = blocks[end].template.body
                    if isinstance(other, OWord) and other.keyword == "endsub" and _same_label(other, blocks[end],
                                                                                               label, block):
                        index = end + 1
                        break
                else:
                    return
                continue
            if body.keyword is not None:
                return
            label = body.label
            if isinstance(label, str):
                program.name = f"O<{label}>" if label else None
            elif isinstance(label, (Const, Hole)):
                value = block.literal(label)
                program.name = f"O{int(value)}" if value == int(value) else None
            else:
                return
            block.template = Template(None)
            return


def _same_label(word: OWord, block: Block, label: Any, label_block: Block) -> bool:
    if isinstance(label, str) or isinstance(word.label, str):
        return bool(word.label == label)
    if isinstance(label, (Const, Hole)) and isinstance(word.label, (Const, Hole)):
        return bool(block.literal(word.label) == label_block.literal(label))
    return False


def _over_budget(budget: int, line_no: int) -> Diagnostic:
    return Diagnostic("E310", line_no, 1, f"parsing the program spent the run's work budget ({budget} expression "
                      f"nodes, blocks and operations in all) by line {line_no}: its lines differ too much in shape "
                      "to be read in bounded time", "raise --max-work if this is intended")


def _comment_at_end(line: str) -> bool:
    """The line is plain but for one closed comment at its end that is no operator message: its shape is its
    code's shape and ``()`` (shape.shape_of), whatever the comment says."""
    at = line.find("(")
    return (at >= 0 and line.find(")") == len(line) - 1 and line.find("(", at + 1) < 0 and ";" not in line
            and '"' not in line and "<" not in line and not line[at + 1:].lstrip().upper().startswith(MESSAGE_KINDS))


def _shaped(text: str) -> tuple[list[str], tuple[float, ...]] | None:
    """Every line's fast shape and every lifted number's value, in one pass over the text (shape.fast_shapes);
    None where the per-line path must read every line: a HOLE in the text, a number beyond a double."""
    shaped = fast_shapes(text)
    if shaped is None:
        return None
    shapes, texts = shaped
    values = _floats(texts)
    if _INF in values:
        return None
    return shapes, values


def _token_text(line: str, col: int) -> str:
    rest = line[col - 1 :]
    match = _NUMBER_RE.match(rest)
    if match:
        return match.group(0)
    match = re.match(r"[A-Za-z_]+|\S", rest)
    return match.group(0) if match else rest[:1]


_LONE_CR = re.compile(r"\r(?!\n)")


def _line_ends(text: str) -> str:
    """A lone CR ends a line, as a CR LF or a LF does (old Mac files, some controllers' editors): the text
    with it read as LF.  (A CR LF's CR is taken off each line by the parser.)"""
    return _LONE_CR.sub("\n", text) if "\r" in text else text


def decode(data: bytes | str) -> tuple[str, Diagnostic | None]:
    """Bytes -> text (every line end read as LF), or the diagnostic that says where the file is not text."""
    if isinstance(data, str):
        problem = _nul(data, "\0", "\n")
        return ("", problem) if problem else (_line_ends(data), None)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    problem = _nul(data, b"\0", b"\n")  # binary, whatever else it is
    if problem:
        return "", problem
    try:
        return _line_ends(data.decode("utf-8")), None
    except UnicodeDecodeError as exc:
        before = data[: exc.start]
        line = before.count(b"\n") + 1
        column = len(before[before.rfind(b"\n") + 1 :].decode("utf-8", "replace")) + 1
        return "", Diagnostic(
            "E101", line, column, f"byte 0x{data[exc.start]:02x} is not UTF-8 text", "save the program as UTF-8"
        )


def _nul(data: Any, nul: Any, newline: Any) -> Diagnostic | None:
    at = data.find(nul)
    if at < 0:
        return None
    before = data[:at]
    line, column = before.count(newline) + 1, at - (before.rfind(newline) + 1) + 1
    return Diagnostic("E102", line, column, "the file holds NUL bytes: is it a binary file?", "check the file name")


_default_parser: Parser | None = None


def parse_program(data: bytes | str, path: str = "<string>", budget: int | None = None,
                  previous: Program | None = None) -> Program:
    global _default_parser
    if _default_parser is None:
        _default_parser = Parser()
    return _default_parser.parse(data, path, budget, previous)
